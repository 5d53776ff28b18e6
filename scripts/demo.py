"""The main job: a full rearrangement in the simulated cell with the shipped models.

It needs the whole node graph (perception, coordinator, actors: issues 5-7) and the
bring-up of issue 9; until those land it says exactly what is missing.
"""

from rearrange_common.unavailable import exit_not_available

if __name__ == "__main__":
    exit_not_available("make demo (a full rearrangement in the simulated cell)", 9)
