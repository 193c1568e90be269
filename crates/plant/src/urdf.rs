//! URDF export of a serial chain, for viewing in Foxglove or RViz and for loading into
//! other robotics tools.
//!
//! Writes into any [`core::fmt::Write`] (a `String` with std, a fixed buffer on a
//! microcontroller), so it needs no allocation. Links are named `<prefix>link_<i>`,
//! joints `<prefix>joint_<i>`; each link gets its inertial block from the chain's data
//! and a cylinder visual along the link frame's x axis (z for vertical links) when a
//! length is given.

use crate::rigid_body::SerialChain;
use core::fmt::{self, Write};
use nalgebra::Matrix3;

/// Visual description of one link for the URDF (geometry only; dynamics come from
/// the chain).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkVisual {
    /// Cylinder length, m.
    pub length: f64,
    /// Cylinder radius, m.
    pub radius: f64,
    /// The cylinder lies along the link frame's z axis instead of x.
    pub along_z: bool,
}

/// Roll–pitch–yaw (URDF's fixed-axis convention, `R = Rz(yaw) Ry(pitch) Rx(roll)`) of
/// a rotation matrix.
pub fn rpy(r: &Matrix3<f64>) -> (f64, f64, f64) {
    let pitch = libm::asin((-r[(2, 0)]).clamp(-1.0, 1.0));
    if libm::fabs(r[(2, 0)]) < 1.0 - 1e-12 {
        (
            libm::atan2(r[(2, 1)], r[(2, 2)]),
            pitch,
            libm::atan2(r[(1, 0)], r[(0, 0)]),
        )
    } else {
        // Gimbal lock: put all of the remaining rotation in yaw.
        (0.0, pitch, libm::atan2(-r[(0, 1)], r[(1, 1)]))
    }
}

/// Writes `chain` as a URDF robot named `name`, with revolute joints limited to
/// `±limit` rad and `effort` N·m, and an optional fixed end-effector frame at
/// `end_effector` (in the last link's frame).
pub fn write_urdf<const N: usize, W: Write>(
    out: &mut W,
    name: &str,
    chain: &SerialChain<N>,
    visuals: &[LinkVisual; N],
    limit: f64,
    effort: f64,
    end_effector: Option<[f64; 3]>,
) -> fmt::Result {
    writeln!(out, "<?xml version=\"1.0\"?>")?;
    writeln!(out, "<robot name=\"{name}\">")?;
    writeln!(out, "  <link name=\"base_link\"/>")?;
    for i in 0..N {
        let l = &chain.links[i];
        let v = &visuals[i];
        let inertia = &l.inertia;
        writeln!(out, "  <link name=\"link_{}\">", i + 1)?;
        writeln!(out, "    <inertial>")?;
        writeln!(
            out,
            "      <origin xyz=\"{} {} {}\" rpy=\"0 0 0\"/>",
            l.com.x, l.com.y, l.com.z
        )?;
        writeln!(out, "      <mass value=\"{}\"/>", l.mass)?;
        writeln!(
            out,
            "      <inertia ixx=\"{}\" ixy=\"{}\" ixz=\"{}\" iyy=\"{}\" iyz=\"{}\" izz=\"{}\"/>",
            inertia[(0, 0)],
            inertia[(0, 1)],
            inertia[(0, 2)],
            inertia[(1, 1)],
            inertia[(1, 2)],
            inertia[(2, 2)]
        )?;
        writeln!(out, "    </inertial>")?;
        // URDF cylinders lie along z; turn them onto x for links that extend along x.
        let (xyz, rpy_vis) = if v.along_z {
            ((0.0, 0.0, v.length / 2.0), "0 0 0")
        } else {
            ((v.length / 2.0, 0.0, 0.0), "0 1.5707963267948966 0")
        };
        writeln!(out, "    <visual>")?;
        writeln!(
            out,
            "      <origin xyz=\"{} {} {}\" rpy=\"{}\"/>",
            xyz.0, xyz.1, xyz.2, rpy_vis
        )?;
        writeln!(
            out,
            "      <geometry><cylinder radius=\"{}\" length=\"{}\"/></geometry>",
            v.radius, v.length
        )?;
        writeln!(out, "    </visual>")?;
        writeln!(out, "  </link>")?;
        let j = &chain.joints[i];
        let (r, p, y) = rpy(&j.rotation);
        writeln!(out, "  <joint name=\"joint_{}\" type=\"revolute\">", i + 1)?;
        if i == 0 {
            writeln!(out, "    <parent link=\"base_link\"/>")?;
        } else {
            writeln!(out, "    <parent link=\"link_{i}\"/>")?;
        }
        writeln!(out, "    <child link=\"link_{}\"/>", i + 1)?;
        writeln!(
            out,
            "    <origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/>",
            j.origin.x, j.origin.y, j.origin.z, r, p, y
        )?;
        writeln!(
            out,
            "    <axis xyz=\"{} {} {}\"/>",
            j.axis.x, j.axis.y, j.axis.z
        )?;
        writeln!(
            out,
            "    <limit lower=\"{}\" upper=\"{}\" effort=\"{}\" velocity=\"10\"/>",
            -limit, limit, effort
        )?;
        writeln!(out, "  </joint>")?;
    }
    if let Some(ee) = end_effector {
        writeln!(out, "  <link name=\"end_effector\"/>")?;
        writeln!(out, "  <joint name=\"end_effector_joint\" type=\"fixed\">")?;
        writeln!(out, "    <parent link=\"link_{N}\"/>")?;
        writeln!(out, "    <child link=\"end_effector\"/>")?;
        writeln!(
            out,
            "    <origin xyz=\"{} {} {}\" rpy=\"0 0 0\"/>",
            ee[0], ee[1], ee[2]
        )?;
        writeln!(out, "  </joint>")?;
    }
    writeln!(out, "</robot>")
}
