# Relative to the main file's dir (pbrt-v3): inc/second.inc exists only there.
Include "inc/second.inc"
# Exists only next to this file: the fallback.
Include "local-only.inc"
# Exists both in the main dir and here: pbrt-v3 takes the main dir's.
Include "both.inc"
