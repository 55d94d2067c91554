//! The FMI 2.0 and FMI 3.0 Co-Simulation entry points of `nn_adaptive_ctrl`.
fmi2::export_fmu!(nn_adaptive_ctrl::NnAdaptiveCtrl);
fmi3::export_fmu!(nn_adaptive_ctrl::NnAdaptiveCtrl);
