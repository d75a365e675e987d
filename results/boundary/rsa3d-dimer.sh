#!/bin/bash
# The thesis dimer in a free box, polyrsa against RSA3D with the same reference point.
# polyrsa's dimer: disks of radius 1/3, centres 1/3 apart, cells of side 1; RSA3D's (run_dimer.sh
# "thesis"): radius 1, centres 1 apart. So a polyrsa box of L cells is RSA3D's box of side 3L in
# its units: L = 50 -> box area 22500. polyrsa's position is the enclosing circle's centre (the
# midpoint); RSA3D centres a Polydisk on one disk unless the attributes end in
# "dontcenter INSPHERE_RADIUS" (RSA3D's Polydisk.cpp), which keeps the midpoint as the origin.
# The inscribed circle about the midpoint has radius sqrt(3)/2 (the waist), in RSA3D's units.
# run_boundary_dc.sh is run_boundary.sh (rsa3d-runs.sh) with THESIS_TAIL appended to the thesis
# dimer's attributes.
cd /tmp
R=/tmp/rsa3d-out/run_boundary_dc.sh
# made from run_boundary.sh (see rsa3d-runs.sh) by
sed 's|ATTR="2 xy -0.5 0 1 0.5 0 1 $AREA" ;;|ATTR="2 xy -0.5 0 1 0.5 0 1 $AREA${THESIS_TAIL:+ $THESIS_TAIL}" ;;|' \
    /tmp/rsa3d-out/run_boundary.sh > $R && chmod +x $R
BOUNDARY=free THESIS_TAIL="dontcenter 0.8660254037844386" WORKDIR=/tmp/r3-dimer-free-mid SEED=2000 nice $R thesis 22500 2 1000 > /tmp/r3-dimer-free-mid.txt 2>&1
BOUNDARY=free WORKDIR=/tmp/r3-dimer-free-disk SEED=3000 nice $R thesis 22500 2 500 > /tmp/r3-dimer-free-disk.txt 2>&1
nice /tmp/polyrsa-head run --backend cpu --world 50 --boundary free --collectors 1000 --seed 1000 --packing-format npy --quiet --out /tmp/p-dimer-free50 --force > /tmp/p-dimer-free50.txt 2>&1
echo done > /tmp/rsa3d-dimer.done
