"""Learning the relational affordance model from exploration data (the paper's section 4.2).

    schema      the exploration CSV (Table 1 of the paper, perceived and true effects): read, write
    lcg         maximum-likelihood Gaussian and linear-Gaussian fits (the LCG of Figure 9)
    region      the interaction region approx_ok as box bounds on distX/distY
    model       per-configuration fits with pooling, and the left-arm mirror
    dcwriter    the learned model as a DC program that includes transition.dc
    validation  held-out metrics from predictive samples of any DC program

Pure numpy: nothing here imports Drake.
"""
