evaluate:
  envelope:
    alpha_step: 0.25
