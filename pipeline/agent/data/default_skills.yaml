# Default (pretrained) kitchen skill library for the dialogue agent.
# Names and descriptions mirror sim.skills.SKILLS (the lead's sim); when that module exists the
# agent prefers its descriptions. `aliases` are extra phrasings per skill (the "description +
# phrasing set" of the matcher); they are written independently of the calibration paraphrases in
# paraphrases.yaml (a test checks the two sets share no string).
skills:
  place_bread:
    description: put a bread slice from the board onto the plate
    aliases: [place the bottom bread slice on the plate]
  place_cheese:
    description: put a cheese slice onto the bread
    aliases: [place the cheese slice on the bread]
  place_lettuce:
    description: put a lettuce leaf onto the sandwich
    aliases: [place the lettuce on the sandwich]
  place_tomato:
    description: put a tomato slice onto the sandwich
    aliases: [place the tomato slice on the sandwich]
  place_top_bread:
    description: close the sandwich with the top bread slice
    aliases: [put the top slice of bread on the sandwich]
  apply_butter:
    description: spread butter on the bread with the spatula
    aliases: [apply butter to the bread]
  pour_pepper:
    description: shake pepper over the sandwich
    aliases: [pour pepper onto the sandwich]
  slice_cheese:
    description: cut a slice off the cheese block with the knife
    aliases: [slice the cheese block]
  push_plate:
    description: slide the plate into the serving area
    aliases: [move the plate over to where it is served]
  press_sandwich:
    description: press the closed sandwich down with the spatula
    aliases: [flatten the sandwich with the spatula]
