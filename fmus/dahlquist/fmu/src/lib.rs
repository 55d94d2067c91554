//! The FMI 2.0 and FMI 3.0 Co-Simulation entry points of the `dahlquist` test model.
fmi2::export_fmu!(dahlquist::Dahlquist);
fmi3::export_fmu!(dahlquist::Dahlquist);
