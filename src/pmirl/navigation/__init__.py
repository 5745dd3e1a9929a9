"""The walking-navigation domain (thesis section 4.2): the study the method was built for.

Pipeline of a walking study, one module each:

- :mod:`~pmirl.navigation.actions`: the egocentric action set (headings relative to the walker).
- :mod:`~pmirl.navigation.scenes`: rooms with targets, obstacles and a path (read or generated).
- :mod:`~pmirl.navigation.decisions`: trajectories to (state, action) decisions and module features.
- :mod:`~pmirl.navigation.fit`: the navigation model and its fits per task, subject or trial.
- :mod:`~pmirl.navigation.agents`: Reflex, Random and Modular walking agents.
- :mod:`~pmirl.navigation.evaluate`: agents compared on human decisions, cross-validation,
  module importance.
- :mod:`~pmirl.navigation.simulate`: agents walking scenes; synthetic subjects with known
  parameters. :mod:`~pmirl.navigation.lockstep` walks many of them at once, as the rows of
  :mod:`~pmirl.navigation.walk_batch`'s arrays (``walk_each``: one environment each, the
  reference); :mod:`~pmirl.navigation.walk_features` is the walker's state as module features.
- :mod:`~pmirl.navigation.env`: the Gymnasium environment ``pmirl/Navigation-v0``.
"""
