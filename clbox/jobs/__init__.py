"""Jobs: what a command does from start to end, above the farm that executes its tasks.

The still job (``still``), the resumable sequence job (``sequence``), the time estimate
(``estimate``), ``verify``, the output-folder lock (``lock``) and the checks made before a job
starts (``preflight``: disk space, memory). The farm below executes frame and tile tasks and knows
nothing of jobs; ``anim`` below it says what the frames are.
"""
