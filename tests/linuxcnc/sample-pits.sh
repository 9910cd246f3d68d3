#!/bin/sh
# sample-pits.sh — started by sim.hal (loadusr): copies the pit sampler's
# FIFO to pits.samples, line-buffered so a test reads every sample of a
# program as soon as the program has ended (halsampler's own file output
# is block-buffered until it exits).
exec stdbuf -oL halsampler -c 0 >pits.samples
