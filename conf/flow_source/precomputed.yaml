# The paper's cold start: flow files in OGC's flow_preds/<method> layout, read via the dataset.
_target_: multibody.flow.PrecomputedFlow
method: flowstep3d
