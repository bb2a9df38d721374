"""colada pipeline stages: convert, train, evaluate, deploy, skill library, CLI."""

import warnings

# peft 0.22 warns on import that transformers < 5.6 is deprecated, but LeRobot 0.6.1 caps transformers
# below 5.6 (its `transformers-dep` extra): a warning no user of this stack can act on, printed by every
# command. Only that message is silenced.
warnings.filterwarnings("ignore", message=r"Support for Transformers < 5\.6 is deprecated in PEFT",
                        category=FutureWarning)
