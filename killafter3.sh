#!/bin/bash
D="/work/results/grid13-walker-metalam1/ma3po__MaMuJoCo-Walker2d-2x3:reward_delay=20__seed3"
while [ ! -f "$D/done.json" ]; do sleep 5; done
kill -TERM 968
