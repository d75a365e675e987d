#!/bin/bash
# RSA3D (rsa.2.0, disks) with boundaryConditions = free, boxes of 50 and 100 disk diameters
# (BOX_AREA in units of radius 1: (2L)^2), 2 threads
cd /tmp
BOUNDARY=free WORKDIR=/tmp/rsa3d-free50 SEED=1000 nice /tmp/rsa3d-out/run_boundary.sh disk 10000 2 2000 > /tmp/rsa3d-free50.txt 2>&1
BOUNDARY=free WORKDIR=/tmp/rsa3d-free100 SEED=1000 nice /tmp/rsa3d-out/run_boundary.sh disk 40000 2 500 > /tmp/rsa3d-free100.txt 2>&1
BOUNDARY=periodic WORKDIR=/tmp/rsa3d-per50 SEED=1000 nice /tmp/rsa3d-out/run_boundary.sh disk 10000 2 1000 > /tmp/rsa3d-per50.txt 2>&1
echo done > /tmp/rsa3d-runs.done
