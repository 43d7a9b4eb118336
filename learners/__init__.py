"""learners: warm-start proposers (KNN, CoCo, behaviour cloning) trained offline on solver data."""
