# Word lists for verb- and object-aware skill matching (pipeline/agent/skill_lookup.py).
# classes: the head verb of a command (its first word after politeness words) is mapped to an
#   action class; a skill whose own head verbs (from its name, description, aliases and learned
#   phrasings) all fall in other classes is vetoed for that command. A head word missing from
#   every class (a noun, an unlisted verb) vetoes nothing.
# object check: the first object word of a command (a word of the library's texts that is not a
#   verb, function or unit word) must occur in a skill's texts, else that skill is vetoed.
# (YAML 1.1 reads bare on/off/yes/no as booleans: quote them.)
# Hand-written because no offline lexical resource (WordNet, a POS tagger) is installed; extend freely.
classes:
  place: [put, place, set, lay, add, position, drop, stack, give]
  close: [close, cover, finish, cap]
  cut: [cut, slice, chop, carve, shave, trim]
  spread: [spread, apply, smear, butter, coat, paint, rub]
  sprinkle: [shake, sprinkle, pour, dust, season, pepper, salt, grind, scatter]
  push: [push, slide, move, shove, bring, deliver, serve, nudge, shift]
  press: [press, squash, flatten, squeeze, compress, smash, squish]
  wash: [wash, rinse, clean, wipe, scrub]
  open: [open, unwrap, uncover]
  pick: [pick, grab, take, lift, fetch, hold, get]
  toast: [toast, heat, grill, bake, cook, warm, microwave]
  wrap: [wrap, pack, fold, roll]
politeness: [please, could, can, would, will, you, kindly, now, then, next, and, first, finally,
  afterwards, after, that, robot, just, also, go, ahead, i, want, need, to, "let's", lets, let,
  us, me, step, one, two, three, four, five, last, lastly, ok, okay]
function_words: [a, an, the, some, with, "on", onto, from, into, over, "off", of, to, in, it, its, down,
  up, for, at, by, this, that, these, those, my, your, is, are, be, there, here, more, little, bit,
  all, any, each, other, another, way, area, spot]
unit_words: [slice, slices, piece, pieces, leaf, leaves, top, bottom, first, second, half, layer]
