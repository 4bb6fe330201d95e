"""The paper's 4D swarm dataset (Table II): annotations, statistics, scenario presets.

* :mod:`swarmrt.dataset.annotate` -- frame labels (speed intention, target sector);
* :mod:`swarmrt.dataset.stats` -- Table II statistics and the comparison with the paper;
* :mod:`swarmrt.dataset.paper` -- the published table and our six scenario presets.
"""
