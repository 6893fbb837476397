//! Biovision Hierarchy (BVH) motion files: a reader and a writer.
//!
//! The format (Biovision, 1990s; as documented by M. Meredith and S. Maddock, "Motion capture file
//! formats explained", 2001) is a `HIERARCHY` of joints, each with an `OFFSET` from its parent and a
//! list of `CHANNELS`, followed by `MOTION`: `Frames:`, `Frame Time:` and one line of channel values
//! per frame. A joint's local transform is a translation (its offset, with any position channels
//! replacing the matching component, as the Bandai Namco files expect) and a rotation made of its
//! rotation channels in the listed order, `R = R_first · R_second · R_third` (the first listed
//! channel is the outermost). World transforms compose from the root:
//! `p_j = p_parent + R_parent t_j`, `R_j = R_parent R_local_j`.
//!
//! The reader accepts any channel set and order per joint, End Sites, tabs, CRLF line ends and
//! `#` or `//` comments. Bad input gives a [`BvhError`] with the 1-based line number, never a panic;
//! sizes are bounded (joints, nesting depth, frames) so a file that lies cannot exhaust memory.

use nalgebra::{UnitQuaternion, Vector3};
use std::fmt::Write as _;

/// Most joints a file may declare.
pub const MAX_JOINTS: usize = 4096;
/// Deepest nesting of joints.
pub const MAX_DEPTH: usize = 256;
/// Most frames a file may declare.
pub const MAX_FRAMES: usize = 50_000_000;

/// A BVH file that could not be read: what was wrong and on which (1-based) line.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("line {line}: {message}")]
pub struct BvhError {
    pub line: usize,
    pub message: String,
}

fn err<T>(line: usize, message: impl Into<String>) -> Result<T, BvhError> {
    Err(BvhError {
        line,
        message: message.into(),
    })
}

/// One channel of a joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    pub fn name(self) -> &'static str {
        match self {
            Channel::Xposition => "Xposition",
            Channel::Yposition => "Yposition",
            Channel::Zposition => "Zposition",
            Channel::Xrotation => "Xrotation",
            Channel::Yrotation => "Yrotation",
            Channel::Zrotation => "Zrotation",
        }
    }

    fn parse(s: &str) -> Option<Channel> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xposition" => Channel::Xposition,
            "yposition" => Channel::Yposition,
            "zposition" => Channel::Zposition,
            "xrotation" => Channel::Xrotation,
            "yrotation" => Channel::Yrotation,
            "zrotation" => Channel::Zrotation,
            _ => return None,
        })
    }

    /// The axis (0 = x, 1 = y, 2 = z) and whether this is a position channel.
    pub fn axis(self) -> (usize, bool) {
        match self {
            Channel::Xposition => (0, true),
            Channel::Yposition => (1, true),
            Channel::Zposition => (2, true),
            Channel::Xrotation => (0, false),
            Channel::Yrotation => (1, false),
            Channel::Zrotation => (2, false),
        }
    }
}

/// One joint of the hierarchy. End Sites are joints with no channels and `end_site = true`.
#[derive(Clone, Debug, PartialEq)]
pub struct BvhJoint {
    pub name: String,
    pub parent: Option<usize>,
    pub offset: Vector3<f64>,
    pub channels: Vec<Channel>,
    /// Index of this joint's first value within a frame.
    pub channel_start: usize,
    pub end_site: bool,
}

/// A parsed BVH file: joints in file order (a parent before its children) and the frames.
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    pub joints: Vec<BvhJoint>,
    /// Seconds per frame.
    pub frame_time: f64,
    /// Values per frame (sum of all joints' channel counts).
    pub channel_count: usize,
    /// All frames' values, frame after frame.
    pub values: Vec<f64>,
}

struct Tok<'a> {
    text: &'a str,
    line: usize,
}

/// Splits hierarchy text into tokens with their line numbers; braces are tokens of their own.
fn tokenize_line<'a>(line_text: &'a str, line: usize, out: &mut Vec<Tok<'a>>) {
    let code = strip_comment(line_text);
    for word in code.split_ascii_whitespace() {
        let mut rest = word;
        while !rest.is_empty() {
            if let Some(pos) = rest.find(['{', '}']) {
                if pos > 0 {
                    out.push(Tok {
                        text: &rest[..pos],
                        line,
                    });
                }
                out.push(Tok {
                    text: &rest[pos..pos + 1],
                    line,
                });
                rest = &rest[pos + 1..];
            } else {
                out.push(Tok { text: rest, line });
                break;
            }
        }
    }
}

fn strip_comment(s: &str) -> &str {
    let mut end = s.len();
    if let Some(p) = s.find('#') {
        end = end.min(p);
    }
    if let Some(p) = s.find("//") {
        end = end.min(p);
    }
    &s[..end]
}

/// Exact fast path for decimals (`-12.345`, `5.1e-06`; at most 15 significant digits): the digits
/// as an integer, scaled once by a power of ten of at most 22. Both are exact in f64, so the one
/// correctly rounded multiplication or division gives the same value as `str::parse` (Clinger,
/// "How to read floating point numbers accurately", PLDI 1990). Anything else falls back to
/// `str::parse`.
fn fast_decimal(s: &str) -> Option<f64> {
    const POW10: [f64; 23] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
        1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
    ];
    let b = s.as_bytes();
    let (neg, rest) = match b.first()? {
        b'-' => (true, &b[1..]),
        b'+' => (false, &b[1..]),
        _ => (false, b),
    };
    let mut mant: u64 = 0;
    let mut count = 0usize;
    let mut frac = 0i32;
    let mut dot = false;
    let mut any = false;
    let mut i = 0;
    while i < rest.len() {
        let c = rest[i];
        match c {
            b'0'..=b'9' => {
                if mant != 0 || c != b'0' {
                    count += 1;
                }
                mant = mant * 10 + u64::from(c - b'0');
                any = true;
                if dot {
                    frac += 1;
                }
                if count > 15 || frac > 22 {
                    return None;
                }
            }
            b'.' if !dot => dot = true,
            b'e' | b'E' => break,
            _ => return None,
        }
        i += 1;
    }
    if !any {
        return None;
    }
    let mut exp: i32 = 0;
    if i < rest.len() {
        // Exponent: e[+-]digits, at most three digits.
        let e = &rest[i + 1..];
        let (eneg, digits) = match e.first()? {
            b'-' => (true, &e[1..]),
            b'+' => (false, &e[1..]),
            _ => (false, e),
        };
        if digits.is_empty() || digits.len() > 3 {
            return None;
        }
        for &c in digits {
            if !c.is_ascii_digit() {
                return None;
            }
            exp = exp * 10 + i32::from(c - b'0');
        }
        if eneg {
            exp = -exp;
        }
    }
    let e = exp - frac;
    let m = mant as f64;
    let v = if e >= 0 {
        let p = *POW10.get(e as usize)?;
        // Exact only while the product stays an exactly representable integer.
        if mant > (1u64 << 53) / 10u64.saturating_pow(e as u32).max(1) {
            return None;
        }
        m * p
    } else {
        m / *POW10.get((-e) as usize)?
    };
    Some(if neg { -v } else { v })
}

fn parse_number(s: &str, line: usize, what: &str) -> Result<f64, BvhError> {
    if let Some(v) = fast_decimal(s) {
        return Ok(v);
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => err(line, format!("{what}: `{s}` is not a finite number")),
        Err(_) => err(line, format!("{what}: `{s}` is not a number")),
    }
}

struct HierarchyParser<'a> {
    toks: Vec<Tok<'a>>,
    pos: usize,
    joints: Vec<BvhJoint>,
    channel_count: usize,
    last_line: usize,
}

impl<'a> HierarchyParser<'a> {
    fn next(&mut self, what: &str) -> Result<&Tok<'a>, BvhError> {
        match self.toks.get(self.pos) {
            Some(_) => {
                self.pos += 1;
                Ok(&self.toks[self.pos - 1])
            }
            None => err(
                self.last_line,
                format!("unexpected end of file, expected {what}"),
            ),
        }
    }

    fn peek(&self) -> Option<&Tok<'a>> {
        self.toks.get(self.pos)
    }

    fn expect(&mut self, word: &str) -> Result<usize, BvhError> {
        let t = self.next(&format!("`{word}`"))?;
        if t.text.eq_ignore_ascii_case(word) {
            Ok(t.line)
        } else {
            err(t.line, format!("expected `{word}`, found `{}`", t.text))
        }
    }

    /// Reads a joint's name: every token up to the opening brace.
    fn name(&mut self, line: usize) -> Result<String, BvhError> {
        let mut parts = Vec::new();
        while let Some(t) = self.peek() {
            if t.text == "{" || t.line != line {
                break;
            }
            parts.push(t.text);
            self.pos += 1;
        }
        if parts.is_empty() {
            return err(line, "joint has no name");
        }
        Ok(parts.join(" "))
    }

    fn offset(&mut self) -> Result<Vector3<f64>, BvhError> {
        self.expect("OFFSET")?;
        let mut v = Vector3::zeros();
        for i in 0..3 {
            let t = self.next("an OFFSET coordinate")?;
            v[i] = parse_number(t.text, t.line, "OFFSET")?;
        }
        Ok(v)
    }

    fn joint(&mut self, parent: Option<usize>, depth: usize, line: usize) -> Result<(), BvhError> {
        if depth > MAX_DEPTH {
            return err(line, format!("joints nested deeper than {MAX_DEPTH}"));
        }
        if self.joints.len() >= MAX_JOINTS {
            return err(line, format!("more than {MAX_JOINTS} joints"));
        }
        let name = self.name(line)?;
        self.expect("{")?;
        let offset = self.offset()?;
        let ch_line = self.expect("CHANNELS")?;
        let t = self.next("the channel count")?;
        let (n_line, n_text) = (t.line, t.text);
        let n: usize = n_text.parse().map_err(|_| BvhError {
            line: n_line,
            message: format!("channel count `{n_text}` is not a whole number"),
        })?;
        if n > 6 {
            return err(
                n_line,
                format!("{n} channels on joint `{name}` (at most 6)"),
            );
        }
        let mut channels = Vec::with_capacity(n);
        for _ in 0..n {
            let t = self.next("a channel name")?;
            let c = Channel::parse(t.text).ok_or_else(|| BvhError {
                line: t.line,
                message: format!(
                    "`{}` is not a channel (joint `{name}` declares {n} channels)",
                    t.text
                ),
            })?;
            if channels.contains(&c) {
                return err(
                    t.line,
                    format!("channel {} repeated on joint `{name}`", c.name()),
                );
            }
            channels.push(c);
        }
        let _ = ch_line;
        let index = self.joints.len();
        self.joints.push(BvhJoint {
            name,
            parent,
            offset,
            channels,
            channel_start: self.channel_count,
            end_site: false,
        });
        self.channel_count += n;
        loop {
            let t = self.next("`JOINT`, `End Site` or `}`")?;
            let (text, line) = (t.text, t.line);
            if text == "}" {
                return Ok(());
            } else if text.eq_ignore_ascii_case("JOINT") {
                self.joint(Some(index), depth + 1, line)?;
            } else if text.eq_ignore_ascii_case("End") {
                if self
                    .peek()
                    .is_some_and(|t| t.text.eq_ignore_ascii_case("Site"))
                {
                    self.pos += 1;
                }
                if self.joints.len() >= MAX_JOINTS {
                    return err(line, format!("more than {MAX_JOINTS} joints"));
                }
                self.expect("{")?;
                let offset = self.offset()?;
                self.expect("}")?;
                let parent_name = self.joints[index].name.clone();
                self.joints.push(BvhJoint {
                    name: format!("{parent_name}_End"),
                    parent: Some(index),
                    offset,
                    channels: Vec::new(),
                    channel_start: self.channel_count,
                    end_site: true,
                });
            } else {
                return err(
                    line,
                    format!("expected `JOINT`, `End Site` or `}}`, found `{text}`"),
                );
            }
        }
    }
}

impl Bvh {
    /// Reads a BVH file from text.
    pub fn parse(text: &str) -> Result<Bvh, BvhError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
        // Hierarchy: every token up to the MOTION keyword.
        let mut toks = Vec::new();
        let mut motion_line = None;
        let mut last_line = 1;
        for (n, l) in lines.by_ref() {
            last_line = n;
            let code = strip_comment(l).trim();
            if code.eq_ignore_ascii_case("MOTION") {
                motion_line = Some(n);
                break;
            }
            tokenize_line(l, n, &mut toks);
        }
        let mut p = HierarchyParser {
            toks,
            pos: 0,
            joints: Vec::new(),
            channel_count: 0,
            last_line,
        };
        p.expect("HIERARCHY")?;
        let root_line = p.expect("ROOT")?;
        p.joint(None, 0, root_line)?;
        if let Some(t) = p.peek() {
            let message = if t.text.eq_ignore_ascii_case("ROOT") {
                "a second ROOT: only one skeleton per file is supported".to_string()
            } else {
                format!("unexpected `{}` after the hierarchy", t.text)
            };
            return err(t.line, message);
        }
        let Some(motion_line) = motion_line else {
            return err(last_line, "no MOTION section");
        };
        let (joints, channel_count) = (p.joints, p.channel_count);

        // Frames: N
        let (frames_line, frames) = loop {
            let Some((n, l)) = lines.next() else {
                return err(motion_line, "MOTION is not followed by `Frames:`");
            };
            let code = strip_comment(l).trim();
            if code.is_empty() {
                continue;
            }
            let Some(rest) = strip_key(code, "Frames:") else {
                return err(n, format!("expected `Frames: N`, found `{code}`"));
            };
            let frames: usize = rest.trim().parse().map_err(|_| BvhError {
                line: n,
                message: format!("frame count `{}` is not a whole number", rest.trim()),
            })?;
            if frames > MAX_FRAMES {
                return err(
                    n,
                    format!("{frames} frames is more than the limit {MAX_FRAMES}"),
                );
            }
            break (n, frames);
        };
        let frame_time = loop {
            let Some((n, l)) = lines.next() else {
                return err(frames_line, "`Frames:` is not followed by `Frame Time:`");
            };
            let code = strip_comment(l).trim();
            if code.is_empty() {
                continue;
            }
            let Some(rest) = strip_key(code, "Frame Time:") else {
                return err(n, format!("expected `Frame Time: T`, found `{code}`"));
            };
            let t = parse_number(rest.trim(), n, "Frame Time")?;
            if t <= 0.0 || t > 3600.0 {
                return err(n, format!("frame time {t} s is not a positive duration"));
            }
            break t;
        };
        if frames > 0 && channel_count == 0 {
            return err(frames_line, "frames declared but no joint has channels");
        }
        // Bound the allocation by the text actually present, not by what the header claims.
        let cap = frames.saturating_mul(channel_count).min(text.len() / 2 + 1);
        let mut values = Vec::with_capacity(cap);
        let mut read = 0usize;
        let mut last = frames_line;
        for (n, l) in lines {
            let code = strip_comment(l);
            let mut count = 0usize;
            let before = values.len();
            for word in code.split_ascii_whitespace() {
                values.push(parse_number(word, n, "frame value")?);
                count += 1;
            }
            if count == 0 {
                continue;
            }
            last = n;
            if count != channel_count {
                values.truncate(before);
                return err(
                    n,
                    format!("frame {} has {count} values, the hierarchy declares {channel_count} channels", read + 1),
                );
            }
            read += 1;
            if read > frames {
                return err(
                    n,
                    format!("more frame lines than the {frames} that `Frames:` declares"),
                );
            }
        }
        if read != frames {
            return err(
                last,
                format!("`Frames:` declares {frames} frames (line {frames_line}) but the file has {read}"),
            );
        }
        Ok(Bvh {
            joints,
            frame_time,
            channel_count,
            values,
        })
    }

    pub fn frame_count(&self) -> usize {
        self.values
            .len()
            .checked_div(self.channel_count)
            .unwrap_or(0)
    }

    pub fn fps(&self) -> f64 {
        1.0 / self.frame_time
    }

    /// One frame's channel values.
    pub fn frame(&self, i: usize) -> &[f64] {
        &self.values[i * self.channel_count..(i + 1) * self.channel_count]
    }

    /// Index of the joint with this exact name (End Sites included).
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// A joint's local translation and rotation in one frame (degrees in the file).
    pub fn local_transform(
        &self,
        joint: usize,
        frame: &[f64],
    ) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let j = &self.joints[joint];
        let mut t = j.offset;
        let mut r = UnitQuaternion::identity();
        for (k, c) in j.channels.iter().enumerate() {
            let v = frame[j.channel_start + k];
            let (axis, is_pos) = c.axis();
            if is_pos {
                t[axis] = v;
            } else {
                let half = v.to_radians() * 0.5;
                let (s, co) = half.sin_cos();
                let mut q = nalgebra::Quaternion::new(co, 0.0, 0.0, 0.0);
                q.coords[axis] = s; // nalgebra stores (i, j, k, w): coords 0..3 are the vector part
                r *= UnitQuaternion::new_unchecked(q);
            }
        }
        (t, r)
    }

    /// World positions and rotations of every joint in frame `i`.
    pub fn global_pose(
        &self,
        i: usize,
        positions: &mut Vec<Vector3<f64>>,
        rotations: &mut Vec<UnitQuaternion<f64>>,
    ) {
        let frame = self.frame(i);
        positions.clear();
        rotations.clear();
        for (k, j) in self.joints.iter().enumerate() {
            let (t, r) = self.local_transform(k, frame);
            match j.parent {
                None => {
                    positions.push(t);
                    rotations.push(r);
                }
                Some(p) => {
                    let (pp, pr) = (positions[p], rotations[p]);
                    positions.push(pp + pr * t);
                    rotations.push(pr * r);
                }
            }
        }
    }

    /// Which joints are needed to place `targets`: the targets and all their ancestors.
    pub fn ancestors_mask(&self, targets: &[usize]) -> Vec<bool> {
        let mut need = vec![false; self.joints.len()];
        for &t in targets {
            let mut j = Some(t);
            while let Some(k) = j {
                if k >= need.len() || need[k] {
                    break;
                }
                need[k] = true;
                j = self.joints[k].parent;
            }
        }
        need
    }

    /// Like [`Bvh::global_pose`], but only for the joints `need` marks (see
    /// [`Bvh::ancestors_mask`]); the others are left at the origin.
    pub fn global_pose_masked(
        &self,
        i: usize,
        need: &[bool],
        positions: &mut Vec<Vector3<f64>>,
        rotations: &mut Vec<UnitQuaternion<f64>>,
    ) {
        let frame = self.frame(i);
        positions.clear();
        rotations.clear();
        positions.resize(self.joints.len(), Vector3::zeros());
        rotations.resize(self.joints.len(), UnitQuaternion::identity());
        for (k, j) in self.joints.iter().enumerate() {
            if !need.get(k).copied().unwrap_or(true) {
                continue;
            }
            let (t, r) = self.local_transform(k, frame);
            match j.parent {
                None => {
                    positions[k] = t;
                    rotations[k] = r;
                }
                Some(p) => {
                    let (pp, pr) = (positions[p], rotations[p]);
                    positions[k] = pp + pr * t;
                    rotations[k] = pr * r;
                }
            }
        }
    }

    /// Writes the file as text. Numbers are written in Rust's shortest round-trip form, so the
    /// text reads back to exactly the same values.
    pub fn to_bvh_string(&self) -> String {
        let mut s = String::with_capacity(self.values.len() * 12 + 4096);
        s.push_str("HIERARCHY\n");
        let children = |k: usize| {
            self.joints
                .iter()
                .enumerate()
                .filter(move |(_, j)| j.parent == Some(k))
                .map(|(c, _)| c)
        };
        fn write_joint(
            b: &Bvh,
            s: &mut String,
            k: usize,
            depth: usize,
            children: &dyn Fn(usize) -> Vec<usize>,
        ) {
            let ind = "\t".repeat(depth);
            let j = &b.joints[k];
            if j.end_site {
                let _ = writeln!(s, "{ind}End Site\n{ind}{{");
            } else {
                let kw = if j.parent.is_none() { "ROOT" } else { "JOINT" };
                let _ = writeln!(s, "{ind}{kw} {}\n{ind}{{", j.name);
            }
            let _ = writeln!(
                s,
                "{ind}\tOFFSET {} {} {}",
                j.offset.x, j.offset.y, j.offset.z
            );
            if !j.end_site {
                let _ = write!(s, "{ind}\tCHANNELS {}", j.channels.len());
                for c in &j.channels {
                    let _ = write!(s, " {}", c.name());
                }
                s.push('\n');
            }
            for c in children(k) {
                write_joint(b, s, c, depth + 1, children);
            }
            let _ = writeln!(s, "{ind}}}");
        }
        let kids = |k: usize| children(k).collect::<Vec<_>>();
        if !self.joints.is_empty() {
            write_joint(self, &mut s, 0, 0, &kids);
        }
        let _ = writeln!(
            s,
            "MOTION\nFrames: {}\nFrame Time: {}",
            self.frame_count(),
            self.frame_time
        );
        for f in 0..self.frame_count() {
            let frame = self.frame(f);
            for (i, v) in frame.iter().enumerate() {
                if i > 0 {
                    s.push(' ');
                }
                let _ = write!(s, "{v}");
            }
            s.push('\n');
        }
        s
    }
}

fn strip_key<'a>(code: &'a str, key: &str) -> Option<&'a str> {
    // Accept any whitespace inside the key ("Frame Time:" vs "Frame\tTime:").
    let norm_key: Vec<&str> = key.split_whitespace().collect();
    let mut rest = code;
    for (i, part) in norm_key.iter().enumerate() {
        rest = rest.trim_start();
        if rest.len() < part.len() || !rest[..part.len()].eq_ignore_ascii_case(part) {
            return None;
        }
        rest = &rest[part.len()..];
        if i + 1 < norm_key.len() && !rest.starts_with([' ', '\t']) {
            return None;
        }
    }
    Some(rest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata;
    use rand::{Rng, SeedableRng};

    const SMALL: &str = "HIERARCHY\r\n# a comment\r\nROOT Hips\r\n{\r\n\tOFFSET 0 0 0\r\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\r\n\tJOINT Chest // trailing comment\r\n\t{\r\n\t\tOFFSET 0 10 0\r\n\t\tCHANNELS 3 Yrotation Xrotation Zrotation\r\n\t\tEnd Site\r\n\t\t{\r\n\t\t\tOFFSET 0 5 0\r\n\t\t}\r\n\t}\r\n}\r\nMOTION\r\nFrames: 2\r\nFrame Time: 0.0333333\r\n1 2 3 90 0 0 0 0 0\r\n0 0 0 0 0 0 0 0 90\r\n";

    #[test]
    fn reads_crlf_tabs_comments_and_end_sites() {
        let b = Bvh::parse(SMALL).unwrap();
        assert_eq!(b.joints.len(), 3);
        assert!(b.joints[2].end_site);
        assert_eq!(b.channel_count, 9);
        assert_eq!(b.frame_count(), 2);
        assert!((b.fps() - 30.0).abs() < 1e-3);
        let (mut p, mut r) = (Vec::new(), Vec::new());
        b.global_pose(0, &mut p, &mut r);
        // Root at (1,2,3) rotated 90° about Z: the chest's +Y offset points to -X.
        assert!(
            (p[1] - Vector3::new(1.0 - 10.0, 2.0, 3.0)).norm() < 1e-9,
            "{:?}",
            p[1]
        );
        b.global_pose(1, &mut p, &mut r);
        // Chest rotated about its own Z by 90°: the end site's +Y goes to -X.
        assert!(
            (p[2] - Vector3::new(-5.0, 10.0, 0.0)).norm() < 1e-9,
            "{:?}",
            p[2]
        );
    }

    #[test]
    fn channel_order_is_outermost_first() {
        let text = SMALL.replace(
            "CHANNELS 3 Yrotation Xrotation Zrotation",
            "CHANNELS 3 Zrotation Xrotation Yrotation",
        );
        let b = Bvh::parse(&text).unwrap();
        let f = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 30.0, 40.0, 50.0];
        let (_, r) = b.local_transform(1, &f);
        let expect = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians())
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 40f64.to_radians())
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 50f64.to_radians());
        assert!(r.angle_to(&expect) < 1e-12);
    }

    #[test]
    fn errors_name_the_line() {
        let cases = [
            (SMALL.replace("Frames: 2", "Frames: 3"), 21),
            (SMALL.replace("Frames: 2", "Frames: 4000000000"), 18),
            (SMALL.replace("0 0 0 0 0 0 0 0 90", "0 0 0 0 0 0 0 90"), 21),
            (SMALL.replace("1 2 3 90", "1 x 3 90"), 20),
            (SMALL.replace("CHANNELS 3", "CHANNELS 4"), 11),
            (SMALL.replace("OFFSET 0 10 0", "OFFSET 0 nan 0"), 9),
            (SMALL.replace("Frame Time: 0.0333333", "Frame Time: -1"), 19),
        ];
        for (text, line) in cases {
            let e = Bvh::parse(&text).unwrap_err();
            assert_eq!(e.line, line, "{e}");
        }
        let deep = format!(
            "HIERARCHY\nROOT a\n{{\nOFFSET 0 0 0\nCHANNELS 0\n{}",
            "JOINT b\n{\nOFFSET 0 0 0\nCHANNELS 0\n".repeat(1000)
        );
        let e = Bvh::parse(&deep).unwrap_err();
        assert!(e.message.contains("nested deeper"), "{e}");
        let e = Bvh::parse("").unwrap_err();
        assert_eq!(e.line, 1);
    }

    #[test]
    fn fast_decimal_matches_std_parse() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..100_000 {
            let v: f64 = rng.gen_range(-1e4..1e4);
            for text in [
                format!("{v}"),
                format!("{v:.4}"),
                format!("{v:.6}"),
                format!("{:.0}", v),
            ] {
                let expect: f64 = text.parse().unwrap();
                assert_eq!(
                    fast_decimal(&text).unwrap_or(expect).to_bits(),
                    expect.to_bits(),
                    "{text}"
                );
            }
        }
        for text in ["5.1072e-06", "-1.23785e-05", "1e5", "2.5E+3", "0.001e2"] {
            let expect: f64 = text.parse().unwrap();
            assert_eq!(
                fast_decimal(text).map(f64::to_bits),
                Some(expect.to_bits()),
                "{text}"
            );
        }
        for bad in [
            "", "-", ".", "1.2.3", "nan", "0x10", "--1", "1e", "1e+", "1e9999", "e5",
        ] {
            assert!(fast_decimal(bad).is_none(), "{bad}");
        }
        assert_eq!(fast_decimal("-0.000"), Some(-0.0));
        assert_eq!(fast_decimal("007.50"), Some(7.5));
    }

    #[test]
    fn writer_round_trips_exactly() {
        let b = Bvh::parse(SMALL).unwrap();
        let again = Bvh::parse(&b.to_bvh_string()).unwrap();
        assert_eq!(b, again);
    }

    #[test]
    fn every_real_file_round_trips() {
        let Some(files) = testdata::all_bvh_files() else {
            return;
        };
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            let b = Bvh::parse(&text).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            assert!(b.frame_count() > 0);
            let again = Bvh::parse(&b.to_bvh_string()).unwrap();
            assert_eq!(b.joints.len(), again.joints.len());
            let worst = b
                .values
                .iter()
                .zip(&again.values)
                .map(|(a, c)| (a - c).abs())
                .fold(0.0, f64::max);
            assert!(worst <= 1e-6, "{}: {worst}", f.display());
            assert_eq!(b.values.len(), again.values.len());
        }
    }

    /// Mutates the real files thousands of times; the reader must never panic, and every error must
    /// point at a line that exists.
    #[test]
    fn mutated_real_files_never_panic() {
        let Some(files) = testdata::all_bvh_files() else {
            return;
        };
        // The smaller files keep this quick; every family is represented.
        let mut texts: Vec<String> = files
            .iter()
            .filter_map(|f| std::fs::read_to_string(f).ok())
            .collect();
        texts.sort_by_key(|t| t.len());
        texts.truncate(24);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let garbage = [
            "x",
            "1e999",
            "nan",
            "-",
            "{",
            "}",
            "JOINT",
            "End",
            "CHANNELS",
            "",
            "1.2.3",
            "inf",
            "99999999999999999999",
        ];
        let mut errors = 0;
        for _ in 0..5000 {
            let text = &texts[rng.gen_range(0..texts.len())];
            let lines_total = text.lines().count() + 1;
            let mut toks: Vec<String> = text
                .split_inclusive([' ', '\n', '\t'])
                .map(str::to_string)
                .collect();
            let mutated = match rng.gen_range(0..7) {
                0 => text[..text.floor_char_boundary_compat(rng.gen_range(0..text.len()))]
                    .to_string(),
                1 => {
                    for _ in 0..rng.gen_range(1..4) {
                        let i = rng.gen_range(0..toks.len());
                        toks.remove(i);
                    }
                    toks.concat()
                }
                2 => {
                    let i = rng.gen_range(0..toks.len());
                    let t = toks[i].clone();
                    toks.insert(i, t);
                    toks.concat()
                }
                3 => {
                    for _ in 0..rng.gen_range(1..4) {
                        let i = rng.gen_range(0..toks.len());
                        let g = garbage[rng.gen_range(0..garbage.len())];
                        let end = if toks[i].ends_with('\n') { "\n" } else { " " };
                        toks[i] = format!("{g}{end}");
                    }
                    toks.concat()
                }
                4 => {
                    let n = rng.gen_range(0..9);
                    let from = ["CHANNELS 6", "CHANNELS 3"][rng.gen_range(0..2)];
                    text.replacen(from, &format!("CHANNELS {n}"), 1)
                }
                5 => {
                    let n: u64 = [0, 1, 2, 1_000_000_000, u64::MAX / 3][rng.gen_range(0..5)];
                    let start = text.find("Frames:").unwrap_or(0);
                    let end = text[start..].find('\n').map_or(text.len(), |e| start + e);
                    format!("{}Frames: {n}{}", &text[..start], &text[end..])
                }
                _ => text.replace('\n', if rng.gen_bool(0.5) { "\r\n" } else { "\n\n" }),
            };
            match Bvh::parse(&mutated) {
                Ok(b) => assert_eq!(b.values.len(), b.frame_count() * b.channel_count),
                Err(e) => {
                    errors += 1;
                    assert!(e.line >= 1 && e.line <= lines_total * 2, "{e}");
                    assert!(!e.message.is_empty());
                }
            }
        }
        assert!(
            errors > 2000,
            "only {errors} of the mutations were rejected"
        );
    }

    trait FloorBoundary {
        fn floor_char_boundary_compat(&self, i: usize) -> usize;
    }
    impl FloorBoundary for str {
        fn floor_char_boundary_compat(&self, mut i: usize) -> usize {
            while !self.is_char_boundary(i) {
                i -= 1;
            }
            i
        }
    }
}
