//! The Manus platform's servo table (`servos.yaml`): one entry per motor in joint order,
//! `{id, min, max, center, factor}` — the I²C address, the tick range, the ticks at joint zero and the
//! radians per tick, `q = (ticks − center)·factor`. Manus's `manus-openservo` reads it under a
//! `motors:` key; its calibration tool writes the bare list. Both are read.
//!
//! ```yaml
//! motors:
//!   - {id: 17, min: 164, max: 3920, center: 2264, factor: 0.0009380807}
//!   - {id: 18, min: 540, max: 3920, center: 880, factor: 0.0009349769}
//! ```

use std::path::Path;

use yaml_rust2::parser::{Event, MarkedEventReceiver, Parser};
use yaml_rust2::scanner::Marker;

use super::{MAX_POSITION_TICKS, ServoTable};
use crate::{DriverError, ServoJoint};

/// Largest servo table read: a handful of motors is a few hundred bytes.
const MAX_TABLE_BYTES: usize = 64 * 1024;
/// Most motors in one table (more than any arm on one I²C bus).
const MAX_MOTORS: usize = 32;

/// A YAML node with the line it starts on.
#[derive(Debug, Clone)]
enum Node {
    Scalar(String, usize),
    Seq(Vec<Node>, usize),
    Map(Vec<(String, Node)>, usize),
}

impl Node {
    fn line(&self) -> usize {
        match self {
            Self::Scalar(_, l) | Self::Seq(_, l) | Self::Map(_, l) => *l,
        }
    }

    fn get(&self, key: &str) -> Option<&Node> {
        match self {
            Self::Map(entries, _) => entries.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }
}

/// Builds [`Node`]s from parser events; refuses aliases (no table needs one, and expanding them is
/// how a small file becomes a huge one).
#[derive(Default)]
struct Builder {
    stack: Vec<(Node, Option<String>)>,
    root: Option<Node>,
    error: Option<(String, usize)>,
}

impl Builder {
    fn attach(&mut self, node: Node) {
        let Some((top, key)) = self.stack.last_mut() else {
            if self.root.is_none() {
                self.root = Some(node);
            }
            return;
        };
        match top {
            Node::Seq(items, _) => items.push(node),
            Node::Map(entries, _) => match (key.take(), node) {
                (Some(k), v) => entries.push((k, v)),
                (None, Node::Scalar(k, _)) => *key = Some(k),
                (None, other) => {
                    self.error = Some(("a mapping key must be plain text".into(), other.line()))
                }
            },
            Node::Scalar(..) => {}
        }
    }
}

impl MarkedEventReceiver for Builder {
    fn on_event(&mut self, ev: Event, mark: Marker) {
        let line = mark.line();
        match ev {
            Event::Alias(_) => {
                self.error
                    .get_or_insert(("aliases are not allowed in a servo table".into(), line));
            }
            Event::Scalar(v, ..) => self.attach(Node::Scalar(v, line)),
            Event::SequenceStart(..) => self.stack.push((Node::Seq(Vec::new(), line), None)),
            Event::MappingStart(..) => self.stack.push((Node::Map(Vec::new(), line), None)),
            Event::SequenceEnd | Event::MappingEnd => {
                if let Some((node, _)) = self.stack.pop() {
                    self.attach(node);
                }
            }
            _ => {}
        }
    }
}

/// The servos of a Manus servo table, in joint order; `path` names the file in errors, which give
/// the line and the field.
pub fn servo_table_from_manus_yaml(
    text: &str,
    path: &Path,
) -> Result<Vec<ServoJoint>, DriverError> {
    let err = |line: usize, reason: String| DriverError::RigFile {
        path: path.to_owned(),
        reason: format!("line {line}: {reason}"),
    };
    if text.len() > MAX_TABLE_BYTES {
        return Err(err(
            1,
            format!(
                "{} bytes is no servo table (at most {MAX_TABLE_BYTES})",
                text.len()
            ),
        ));
    }
    let mut b = Builder::default();
    Parser::new_from_str(text)
        .load(&mut b, false)
        .map_err(|e| err(e.marker().line(), e.to_string()))?;
    if let Some((reason, line)) = b.error {
        return Err(err(line, reason));
    }
    let root = b.root.ok_or_else(|| err(1, "empty YAML document".into()))?;
    let list = match root.get("motors").unwrap_or(&root) {
        Node::Seq(items, _) => items,
        other => {
            return Err(err(
                other.line(),
                "expected a list of motors (under `motors:`)".into(),
            ));
        }
    };
    if list.is_empty() || list.len() > MAX_MOTORS {
        return Err(err(
            root.line(),
            format!("{} motors: expected 1 to {MAX_MOTORS}", list.len()),
        ));
    }
    list.iter()
        .enumerate()
        .map(|(i, m)| {
            let field = |key: &str| -> Result<(&str, usize), DriverError> {
                match m.get(key) {
                    Some(Node::Scalar(v, line)) => Ok((v.as_str(), *line)),
                    Some(other) => Err(err(other.line(), format!("motors[{i}].{key}: expected a number"))),
                    None => Err(err(m.line(), format!("motors[{i}]: missing `{key}`"))),
                }
            };
            let int = |key: &str, lo: i64, hi: i64| -> Result<i64, DriverError> {
                let (v, line) = field(key)?;
                v.parse::<i64>()
                    .ok()
                    .filter(|x| (lo..=hi).contains(x))
                    .ok_or_else(|| err(line, format!("motors[{i}].{key} = {v}: expected an integer in {lo}..={hi}")))
            };
            let ticks = i64::from(MAX_POSITION_TICKS);
            let id = int("id", 0x08, 0x77)? as u8;
            let (min, max) = (int("min", 0, ticks)?, int("max", 0, ticks)?);
            let center = int("center", 0, ticks)?;
            let (f, line) = field("factor")?;
            let factor = f
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() && *x != 0.0 && x.abs() < 1.0)
                .ok_or_else(|| err(line, format!("motors[{i}].factor = {f}: expected radians per tick, nonzero and below 1")))?;
            if min >= max {
                return Err(err(m.line(), format!("motors[{i}]: min = {min} is not below max = {max}")));
            }
            let table = ServoTable {
                min_ticks: min as i32,
                max_ticks: max as i32,
                center_ticks: center as i32,
                factor_rad_per_tick: factor,
            };
            let map = table.to_joint_map().map_err(|e| err(m.line(), format!("motors[{i}]: {e}")))?;
            Ok(ServoJoint { id, map })
        })
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A published Manus table (`openservorobot.cpp`, the arm with joint 1 centred at 2264), in the
    /// layout of Manus's `servos.yaml`.
    const MANUS_TABLE: &str = "motors:
  - {id: 17, min: 164, max: 3920, center: 2264, factor: 0.0009380807}
  - {id: 18, min: 540, max: 3920, center: 880, factor: 0.0009349769}
  - {id: 19, min: 184, max: 3906, center: 2836, factor: 0.0009304994}
  - {id: 20, min: 16, max: 3732, center: 1836, factor: 0.0008597145}
  - {id: 21, min: 16, max: 4076, center: 2196, factor: 0.0008597145}
";

    #[test]
    fn reads_the_manus_layout_and_the_bare_list_of_the_calibration_tool() {
        let p = Path::new("servos.yaml");
        let joints = servo_table_from_manus_yaml(MANUS_TABLE, p).unwrap();
        assert_eq!(joints.len(), 5);
        assert_eq!(joints[0].id, 0x11);
        assert_eq!(joints[0].map.ticks_from_rad(0, 0.5).unwrap(), 2797);
        assert_eq!(
            (joints[4].map.min_ticks, joints[4].map.max_ticks),
            (16, 4076)
        );
        let bare = "- id: 17\n  min: 164\n  max: 3920\n  center: 2264\n  factor: 0.0009380807\n";
        let one = servo_table_from_manus_yaml(bare, p).unwrap();
        assert_eq!(one[0], joints[0]);
    }

    #[test]
    fn errors_name_the_file_the_line_and_the_field() {
        let p = Path::new("servos.yaml");
        let bad = MANUS_TABLE.replace("max: 3906", "max: 5000");
        let e = servo_table_from_manus_yaml(&bad, p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("servos.yaml") && e.contains("line 4") && e.contains("motors[2].max"),
            "{e}"
        );
        let bad = MANUS_TABLE.replace("factor: 0.0009349769", "factor: .nan");
        let e = servo_table_from_manus_yaml(&bad, p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 3") && e.contains("motors[1].factor"),
            "{e}"
        );
        let bad = MANUS_TABLE.replace("min: 540, max: 3920", "min: 3920, max: 540");
        let e = servo_table_from_manus_yaml(&bad, p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 3") && e.contains("not below"), "{e}");
        let e = servo_table_from_manus_yaml("motors:\n  - {id: 17}\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing `min`"), "{e}");
        let bomb = "a: &a [x, x]\nb: &b [*a, *a]\nmotors: [*b]\n";
        let e = servo_table_from_manus_yaml(bomb, p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("aliases"), "{e}");
    }
}
