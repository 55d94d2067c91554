//! The FMI 2.0 and FMI 3.0 Co-Simulation entry points of `flex_arm_plant`.
fmi2::export_fmu!(flex_arm_plant::FlexArmPlant);
fmi3::export_fmu!(flex_arm_plant::FlexArmPlant);
