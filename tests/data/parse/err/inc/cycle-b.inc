# back to the main file
Include "include_cycle.pbrt"
