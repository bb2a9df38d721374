# Default recipes (task knowledge the agent starts with is empty; these are what the scripted
# study user teaches, and what `study` checks against). Steps are canonical skill names.
recipes:
  veggie sandwich: [place_bread, place_lettuce, place_tomato, pour_pepper, place_top_bread]
  lettuce sandwich with butter: [place_bread, apply_butter, place_lettuce, place_top_bread]
  cheese sandwich: [slice_cheese, place_bread, place_cheese, place_top_bread]
