"""Equal-budget tuning of the controllers (``lqrfl tune``) and its held-out comparison."""
