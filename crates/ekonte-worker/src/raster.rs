//! A small rasteriser for mail: a panel's figure strokes and a message's annotation drawn as
//! round-capped thick lines on a white image, written as PNG.
//!
//! A pixel is painted when its centre lies within half the line width of the segment — the
//! distance from point p to segment ab is |p − (a + t(b − a))| with t = clamp(((p − a)·(b − a)) /
//! |b − a|², 0, 1) — which gives round caps and joins without special cases. Strokes are in the
//! panel's drawing space (`CANVAS_WIDTH` × `CANVAS_HEIGHT` pixels) and scaled to the image.

use ekonte_pose::sketch::StrokeJson;

/// An RGB image.
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pixels: Vec<[u8; 3]>,
}

/// A colour from `#rrggbb`, or grey when it is not one.
pub fn parse_color(hex: &str) -> [u8; 3] {
    let h = hex.trim_start_matches('#');
    let byte = |i: usize| h.get(i..i + 2).and_then(|s| u8::from_str_radix(s, 16).ok());
    match (h.len(), byte(0), byte(2), byte(4)) {
        (6, Some(r), Some(g), Some(b)) => [r, g, b],
        _ => [80, 80, 80],
    }
}

impl Canvas {
    pub fn new(width: u32, height: u32, background: [u8; 3]) -> Canvas {
        Canvas {
            width,
            height,
            pixels: vec![background; (width as usize) * (height as usize)],
        }
    }

    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        (x < self.width && y < self.height)
            .then(|| self.pixels[(y as usize) * (self.width as usize) + x as usize])
    }

    /// Paints the segment a–b with the given width (pixels).
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), width: f64, color: [u8; 3]) {
        let finite = [a.0, a.1, b.0, b.1, width].iter().all(|v| v.is_finite());
        if !finite {
            return;
        }
        let r = (width / 2.0).max(0.5);
        let x0 = (a.0.min(b.0) - r).floor().max(0.0);
        let x1 = (a.0.max(b.0) + r).ceil().min(self.width as f64 - 1.0);
        let y0 = (a.1.min(b.1) - r).floor().max(0.0);
        let y1 = (a.1.max(b.1) + r).ceil().min(self.height as f64 - 1.0);
        if x0 > x1 || y0 > y1 {
            return;
        }
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len2 = dx * dx + dy * dy;
        for y in y0 as u32..=y1 as u32 {
            for x in x0 as u32..=x1 as u32 {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let t = if len2 > 0.0 {
                    (((px - a.0) * dx + (py - a.1) * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (cx, cy) = (a.0 + t * dx - px, a.1 + t * dy - py);
                if cx * cx + cy * cy <= r * r {
                    self.pixels[(y as usize) * (self.width as usize) + x as usize] = color;
                }
            }
        }
    }

    /// Draws strokes given in a `from_w` × `from_h` drawing space, scaled to this image.
    pub fn strokes(
        &mut self,
        strokes: &[StrokeJson],
        from_w: f64,
        from_h: f64,
        width: f64,
        color: [u8; 3],
    ) {
        let sx = self.width as f64 / from_w;
        let sy = self.height as f64 / from_h;
        for s in strokes {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|p| p.len() >= 2)
                .map(|p| (p[0] * sx, p[1] * sy))
                .collect();
            match pts.as_slice() {
                [] => {}
                [only] => self.line(*only, *only, width, color),
                _ => {
                    for w in pts.windows(2) {
                        self.line(w[0], w[1], width, color);
                    }
                }
            }
        }
    }

    /// The image as PNG (8-bit RGB).
    pub fn to_png(&self) -> Result<Vec<u8>, String> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().map_err(|e| e.to_string())?;
            let data: Vec<u8> = self.pixels.iter().flatten().copied().collect();
            w.write_image_data(&data).map_err(|e| e.to_string())?;
        }
        Ok(out)
    }
}

/// Colour of annotation strokes: a red that stands out from most character colours.
pub const ANNOTATION_COLOR: [u8; 3] = [230, 30, 40];

/// A panel as a PNG: a frame, each figure's strokes in its character's colour, then the
/// annotation on top. `figures` pairs strokes with `#rrggbb` colours; all strokes are in the
/// `from_w` × `from_h` drawing space.
pub fn render_panel(
    figures: &[(Vec<StrokeJson>, String)],
    annotation: &[StrokeJson],
    from: (f64, f64),
    size: (u32, u32),
) -> Result<Vec<u8>, String> {
    let mut c = Canvas::new(size.0, size.1, [255, 255, 255]);
    let (w, h) = (size.0 as f64, size.1 as f64);
    let frame = [190, 190, 190];
    for (a, b) in [
        ((0.5, 0.5), (w - 0.5, 0.5)),
        ((w - 0.5, 0.5), (w - 0.5, h - 0.5)),
        ((w - 0.5, h - 0.5), (0.5, h - 0.5)),
        ((0.5, h - 0.5), (0.5, 0.5)),
    ] {
        c.line(a, b, 1.0, frame);
    }
    for (strokes, color) in figures {
        c.strokes(strokes, from.0, from.1, 3.0, parse_color(color));
    }
    c.strokes(annotation, from.0, from.1, 3.0, ANNOTATION_COLOR);
    c.to_png()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_paints_its_pixels_and_no_others() {
        let mut c = Canvas::new(20, 10, [255, 255, 255]);
        c.line((2.0, 5.0), (17.0, 5.0), 2.0, [0, 0, 0]);
        // On the line, at both ends (round caps reach one pixel past), and not above it.
        assert_eq!(c.pixel(10, 4), Some([0, 0, 0]));
        assert_eq!(c.pixel(2, 5), Some([0, 0, 0]));
        assert_eq!(c.pixel(10, 2), Some([255, 255, 255]));
        assert_eq!(c.pixel(19, 5), Some([255, 255, 255]));
        assert_eq!(c.pixel(20, 5), None);
    }

    #[test]
    fn strokes_scale_and_png_decodes() {
        let strokes = vec![StrokeJson {
            id: None,
            points: vec![vec![0.0, 360.0], vec![1280.0, 360.0]],
            part: None,
        }];
        let png_bytes = render_panel(&[], &strokes, (1280.0, 720.0), (64, 36)).expect("encode png");
        let dec = png::Decoder::new(std::io::Cursor::new(png_bytes));
        let mut reader = dec.read_info().expect("png header");
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).expect("png frame");
        assert_eq!((info.width, info.height), (64, 36));
        // The middle row is annotation red, a row well above it white.
        let at = |x: usize, y: usize| {
            let i = (y * 64 + x) * 3;
            [buf[i], buf[i + 1], buf[i + 2]]
        };
        assert_eq!(at(32, 18), ANNOTATION_COLOR);
        assert_eq!(at(32, 8), [255, 255, 255]);
    }

    #[test]
    fn colours_parse() {
        assert_eq!(parse_color("#ff0080"), [255, 0, 128]);
        assert_eq!(parse_color("nonsense"), [80, 80, 80]);
    }
}
