# Scripted participant for `study` (the paper's two-phase human-subjects comparison, in sim).
# Each trial requests one sandwich (alternating), teaches its recipe in phase 1 when asked, says
# yes to every question, and requests the same sandwich again in phase 2.
# `steps` maps each step as the user says it to the kitchen skill it means (ground truth used
# only to score the study, never shown to the agent).
sandwiches:
  veggie sandwich:
    request: can you make me a veggie sandwich
    recipe: "put the bread on the plate, add lettuce, put a tomato slice on it, sprinkle pepper, then close the sandwich with the top slice"
    steps:
      put the bread on the plate: place_bread
      add lettuce: place_lettuce
      put a tomato slice on it: place_tomato
      sprinkle pepper: pour_pepper
      close the sandwich with the top slice: place_top_bread
  lettuce sandwich with butter:
    request: make me a lettuce sandwich with butter
    recipe: "put the bread on the plate, spread butter on it, add lettuce, then close the sandwich with the top slice"
    steps:
      put the bread on the plate: place_bread
      spread butter on it: apply_butter
      add lettuce: place_lettuce
      close the sandwich with the top slice: place_top_bread
answers:
  confirm_plan: "yes"
  propose: "yes"
  demo_request: "sure"
  more_demos: "yes"
  assist_request: "okay"
