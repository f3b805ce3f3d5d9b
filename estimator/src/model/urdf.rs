//! URDF export of the leg's physical parameters (inertial tags), for Pinocchio, MuJoCo and ROS.
//!
//! The plane of motion (x right, y up, pivot axis +z towards the viewer) is mapped onto the usual
//! z-up robotics frame as x → X, y → Z, so the pivot axis +z becomes −Y: both joints are revolute
//! (with limits far outside the motion, so Pinocchio treats them as plain 1-DoF revolute joints) about (0, −1, 0) and the links hang along −Z at q = 0. Gravity is (0, 0, −g).

use super::leg::LegParams;

/// A URDF document for the leg with base link `base`, links `link1`, `link2`, joints `pivot`, `knee`.
/// Inertias are given about each link's centre of mass, isotropic (only I_yy matters in the plane).
pub fn leg_urdf(p: &LegParams, robot_name: &str) -> String {
    leg_urdf_with(p, robot_name, None, false)
}

/// [`leg_urdf`] with an optional XML comment after the XML declaration (any `--` in it is broken up,
/// as XML comments may not contain it) and, when `dynamics` is set, a `<dynamics damping friction>`
/// tag on each joint carrying the viscous and Coulomb friction of `p`.
pub fn leg_urdf_with(
    p: &LegParams,
    robot_name: &str,
    comment: Option<&str>,
    dynamics: bool,
) -> String {
    let dyn_tag = |damping: f64, friction: f64| {
        if dynamics {
            format!("    <dynamics damping=\"{damping:e}\" friction=\"{friction:e}\"/>\n")
        } else {
            String::new()
        }
    };
    let link = |name: &str, m: f64, lc: f64, i: f64| {
        format!(
            "  <link name=\"{name}\">\n    <inertial>\n      <origin xyz=\"0 0 {z:e}\" rpy=\"0 0 0\"/>\n      \
             <mass value=\"{m:e}\"/>\n      <inertia ixx=\"{i:e}\" ixy=\"0\" ixz=\"0\" iyy=\"{i:e}\" iyz=\"0\" izz=\"{i:e}\"/>\n    \
             </inertial>\n  </link>\n",
            z = -lc
        )
    };
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\"?>\n");
    if let Some(c) = comment {
        let mut c = c.to_string();
        while c.contains("--") {
            c = c.replace("--", "- -");
        }
        s.push_str(&format!("<!--\n{c}\n-->\n"));
    }
    s.push_str(&format!("<robot name=\"{robot_name}\">\n"));
    s.push_str("  <link name=\"base\"/>\n");
    s.push_str(&link("link1", p.m1, p.lc1, p.i1));
    s.push_str(&link("link2", p.m2, p.lc2, p.i2));
    s.push_str(&format!(
        "  <joint name=\"pivot\" type=\"revolute\">\n    <parent link=\"base\"/>\n    <child link=\"link1\"/>\n    \
         <origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>\n    <axis xyz=\"0 -1 0\"/>\n    <limit lower=\"-1000\" upper=\"1000\" effort=\"1000\" velocity=\"1000\"/>\n{}  </joint>\n",
        dyn_tag(p.viscous_pivot, p.coulomb_pivot)
    ));
    s.push_str(&format!(
        "  <joint name=\"knee\" type=\"revolute\">\n    <parent link=\"link1\"/>\n    <child link=\"link2\"/>\n    \
         <origin xyz=\"0 0 {z:e}\" rpy=\"0 0 0\"/>\n    <axis xyz=\"0 -1 0\"/>\n    <limit lower=\"-1000\" upper=\"1000\" effort=\"1000\" velocity=\"1000\"/>\n{}  </joint>\n",
        dyn_tag(p.viscous_knee, p.coulomb_knee),
        z = -p.l1
    ));
    s.push_str("</robot>\n");
    s
}
