"""Studies, many runs over a grid of keys: ``study`` (study files), ``sweeps`` (running them on
local workers or Ray, and their results), ``theories`` (the predictions a study's results are
held against) and ``stability`` (the GPI scheme's linearised stability)."""
