//! The FMI 2.0 and FMI 3.0 Co-Simulation entry points of `joint_dob`.
fmi2::export_fmu!(joint_dob::JointDob);
fmi3::export_fmu!(joint_dob::JointDob);
