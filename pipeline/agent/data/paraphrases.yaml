# Paraphrase calibration set for skill lookup (see pipeline/agent/calibration.py).
# Each skill lists ways a user might name it; `unknown` lists requests no kitchen skill performs.
# Entries alternate between the calibration split (even index) and the held-out test split (odd
# index): thresholds are fitted on the first and precision/recall reported on the second.
# Written by hand for this project, independently of the aliases in default_skills.yaml.
skills:
  place_bread:
    - place a slice of bread on the plate
    - put the bread down on the plate
    - start with a slice of bread on the plate
    - lay bread on the plate
    - bread on the plate
    - set a piece of bread onto the plate
    - put the first bread slice on the dish
    - the bread
  place_cheese:
    - put a slice of cheese on the bread
    - place cheese on the bread
    - add the cheese slice
    - lay the cheese on top of the bread
    - cheese on the bread
    - put the sliced cheese onto the sandwich
    - add a slice of cheese to the sandwich
    - drop the cheese on the bread
  place_lettuce:
    - add lettuce
    - put some lettuce on it
    - place a leaf of lettuce on the sandwich
    - lay the lettuce on the bread
    - lettuce
    - add a lettuce leaf to the sandwich
    - put the salad leaf on the sandwich
    - lettuce on top
  place_tomato:
    - add a tomato slice
    - put tomato on the sandwich
    - place the tomato on it
    - lay a slice of tomato onto the lettuce
    - tomato
    - put the sliced tomato on the sandwich
    - add tomato
    - tomato slice on the sandwich
  place_top_bread:
    - put the top slice on
    - close the sandwich
    - cover it with the other slice of bread
    - put the second piece of bread on top
    - the top slice
    - finish with bread on top
    - place the top bread on the sandwich
    - cap the sandwich with bread
  apply_butter:
    - spread butter
    - butter the bread
    - apply some butter on the bread
    - smear butter on the slice
    - butter
    - spread some butter with the spatula
    - put butter on the bread
    - coat the bread with butter
  pour_pepper:
    - sprinkle pepper
    - add pepper
    - pour some pepper on the sandwich
    - season it with pepper
    - pepper
    - shake the pepper shaker over it
    - dust the sandwich with pepper
    - pepper the sandwich
  slice_cheese:
    - slice the cheese
    - cut the cheese
    - cut a slice of cheese
    - slice some cheese off the block
    - cut the cheese block with the knife
    - slice a piece of cheese
    - use the knife to cut cheese
    - chop a slice from the cheese
  push_plate:
    - push the plate to the serving area
    - slide the plate over
    - move the plate to the serving spot
    - serve the plate
    - push the plate away
    - slide the dish to the serving zone
    - deliver the plate
    - move the sandwich plate forward
  press_sandwich:
    - press the sandwich
    - squash the sandwich down
    - press down on the sandwich with the spatula
    - flatten the sandwich
    - press it
    - squeeze the sandwich flat
    - push the sandwich down firmly
    - compress the sandwich with the spatula
unknown:
  - slice the tomato
  - cut the bread in half
  - wash the plate
  - toast the bread
  - open the fridge
  - pick up the knife
  - cut the sandwich diagonally
  - put the plate in the sink
  - pour a glass of water
  - spread jam on the bread
  - add mustard
  - grate the cheese
  - wipe the table
  - put the butter back in the fridge
  - chop the lettuce
  - microwave the sandwich
  - add salt
  - put the knife in the drawer
  - wrap the sandwich
  - peel the tomato
