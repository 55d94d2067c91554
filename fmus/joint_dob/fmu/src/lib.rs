//! The FMI 2.0 Co-Simulation entry points of `joint_dob`.
fmi2::export_fmu!(joint_dob::JointDob);
