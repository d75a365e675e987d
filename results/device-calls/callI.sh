#!/bin/bash
# call I: call G (lanes, series, scale, fibrinogen, gpu suite binary), then call H (thesis gap)
bash .device-bin/callG.sh
export OUT_H=$OUT/thesis-gap; mkdir -p $OUT_H; OUT=$OUT_H bash .device-bin/callH.sh
