//! URDF export of the leg's physical parameters (inertial tags), for Pinocchio, MuJoCo and ROS.
//!
//! The plane of motion (x right, y up, pivot axis +z towards the viewer) is mapped onto the usual
//! z-up robotics frame as x → X, y → Z, so the pivot axis +z becomes −Y: both joints are revolute
//! (with limits far outside the motion, so Pinocchio treats them as plain 1-DoF revolute joints) about (0, −1, 0) and the links hang along −Z at q = 0. Gravity is (0, 0, −g).

use super::leg::LegParams;

/// A URDF document for the leg with base link `base`, links `link1`, `link2`, joints `pivot`, `knee`.
/// Inertias are given about each link's centre of mass, isotropic (only I_yy matters in the plane).
pub fn leg_urdf(p: &LegParams, robot_name: &str) -> String {
    let link = |name: &str, m: f64, lc: f64, i: f64| {
        format!(
            "  <link name=\"{name}\">\n    <inertial>\n      <origin xyz=\"0 0 {z:e}\" rpy=\"0 0 0\"/>\n      \
             <mass value=\"{m:e}\"/>\n      <inertia ixx=\"{i:e}\" ixy=\"0\" ixz=\"0\" iyy=\"{i:e}\" iyz=\"0\" izz=\"{i:e}\"/>\n    \
             </inertial>\n  </link>\n",
            z = -lc
        )
    };
    let mut s = String::new();
    s.push_str(&format!(
        "<?xml version=\"1.0\"?>\n<robot name=\"{robot_name}\">\n"
    ));
    s.push_str("  <link name=\"base\"/>\n");
    s.push_str(&link("link1", p.m1, p.lc1, p.i1));
    s.push_str(&link("link2", p.m2, p.lc2, p.i2));
    s.push_str(
        "  <joint name=\"pivot\" type=\"revolute\">\n    <parent link=\"base\"/>\n    <child link=\"link1\"/>\n    \
         <origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>\n    <axis xyz=\"0 -1 0\"/>\n    <limit lower=\"-1000\" upper=\"1000\" effort=\"1000\" velocity=\"1000\"/>\n  </joint>\n",
    );
    s.push_str(&format!(
        "  <joint name=\"knee\" type=\"revolute\">\n    <parent link=\"link1\"/>\n    <child link=\"link2\"/>\n    \
         <origin xyz=\"0 0 {z:e}\" rpy=\"0 0 0\"/>\n    <axis xyz=\"0 -1 0\"/>\n    <limit lower=\"-1000\" upper=\"1000\" effort=\"1000\" velocity=\"1000\"/>\n  </joint>\n",
        z = -p.l1
    ));
    s.push_str("</robot>\n");
    s
}
