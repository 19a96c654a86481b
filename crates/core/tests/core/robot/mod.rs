//! The robot models and their kinematics: the shipped URDFs against their
//! makers' DH tables, and the IK.

mod dh_check;
mod fr3_dh;
mod ik;
mod ur5e_dh;
