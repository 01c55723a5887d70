//! An animated GIF written frame by frame from RGB buffers, each frame only the
//! rectangle that changed since the one before (the rest left transparent), on one
//! palette for the whole animation.
//!
//! Plotters' own GIF backend encodes every frame whole, each with a palette of its
//! own (a quantiser run per frame when a frame has more than 256 colours): the
//! default run's 267 frames of 720 pixels took 6.9 MB and 15 s that way, 1.1 MB and
//! 1.5 s this way. The `gif` crate encodes; this picks the palette, and per frame the
//! rectangle and its transparent pixels.

use std::io::{self, Write};

use rustc_hash::FxHashMap;

/// An RGB colour.
pub type Rgb = [u8; 3];

/// The colours of a GIF's table at most; one of them is kept for transparency.
pub const MAX_COLOURS: usize = 256;

/// The colours an animation is drawn in: the most frequent of a few sample frames
/// (the background, the grid, the inks, the tints), each other colour (the blends
/// anti-aliasing leaves at edges) mapped to the nearest of them.
#[derive(Debug, Clone)]
pub struct Palette {
    colours: Vec<Rgb>,
    /// Each colour met so far and its index, the nearest one's for a colour not in
    /// the palette.
    index: FxHashMap<Rgb, u8>,
}

impl Palette {
    /// The palette of the frames `samples` (RGB, three bytes a pixel): their most
    /// frequent colours, at most `MAX_COLOURS - 1` (one index is transparency).
    pub fn from_samples<'a>(samples: impl IntoIterator<Item = &'a [u8]>) -> Self {
        let mut counts: FxHashMap<Rgb, u64> = FxHashMap::default();
        for frame in samples {
            for pixel in frame.chunks_exact(3) {
                *counts.entry([pixel[0], pixel[1], pixel[2]]).or_default() += 1;
            }
        }
        let mut ranked: Vec<(Rgb, u64)> = counts.into_iter().collect();
        // Most frequent first; ties by colour, so that one input gives one palette.
        ranked.sort_unstable_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let colours: Vec<Rgb> = ranked
            .into_iter()
            .take(MAX_COLOURS - 1)
            .map(|(c, _)| c)
            .collect();
        let index = colours
            .iter()
            .enumerate()
            .map(|(i, &c)| (c, i as u8))
            .collect();
        Self { colours, index }
    }

    pub fn colours(&self) -> &[Rgb] {
        &self.colours
    }

    /// The index of `c`'s colour: its own, or the nearest one's, by a distance
    /// weighted as the eye is (green most, blue least).
    pub fn index_of(&mut self, c: Rgb) -> u8 {
        if let Some(&i) = self.index.get(&c) {
            return i;
        }
        let distance = |p: &Rgb| {
            let d = |k: usize| i32::from(p[k]) - i32::from(c[k]);
            3 * d(0) * d(0) + 4 * d(1) * d(1) + 2 * d(2) * d(2)
        };
        let nearest = (0..self.colours.len())
            .min_by_key(|&i| distance(&self.colours[i]))
            .unwrap_or(0) as u8;
        self.index.insert(c, nearest);
        nearest
    }

    /// The palette's indices of an RGB frame, into `indices`.
    pub fn map(&mut self, rgb: &[u8], indices: &mut Vec<u8>) {
        indices.clear();
        let mut last: Option<(Rgb, u8)> = None;
        for pixel in rgb.chunks_exact(3) {
            let c = [pixel[0], pixel[1], pixel[2]];
            let i = match last {
                // Most pixels continue a run: no look-up for them.
                Some((colour, i)) if colour == c => i,
                _ => self.index_of(c),
            };
            last = Some((c, i));
            indices.push(i);
        }
    }
}

/// Writes an animated GIF, frame by frame, with the `gif` crate's encoder.
pub struct GifWriter<W: Write> {
    encoder: gif::Encoder<W>,
    size: (u16, u16),
    transparent: u8,
    delay_cs: u16,
    previous: Option<Vec<u8>>,
}

fn encoding(error: gif::EncodingError) -> io::Error {
    match error {
        gif::EncodingError::Io(error) => error,
        other => io::Error::other(other),
    }
}

impl<W: Write> GifWriter<W> {
    /// Starts a GIF of `size` pixels in `palette`'s colours, looping forever, each
    /// frame shown `delay_cs` hundredths of a second.
    pub fn new(out: W, size: (u16, u16), palette: &Palette, delay_cs: u16) -> io::Result<Self> {
        // One more entry than the colours, for transparency.
        let colours = palette.colours();
        let mut table: Vec<u8> = colours.iter().flatten().copied().collect();
        table.extend_from_slice(&[0, 0, 0]);
        let mut encoder = gif::Encoder::new(out, size.0, size.1, &table).map_err(encoding)?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(encoding)?;
        Ok(Self {
            encoder,
            size,
            transparent: colours.len() as u8,
            delay_cs,
            previous: None,
        })
    }

    /// Adds a frame of palette indices, row by row: only the rectangle where it
    /// differs from the frame before, its unchanged pixels transparent.
    pub fn frame(&mut self, indices: &[u8]) -> io::Result<()> {
        let (w, h) = (usize::from(self.size.0), usize::from(self.size.1));
        if indices.len() != w * h {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("a frame of {} pixels for {w} x {h}", indices.len()),
            ));
        }
        let (x0, y0, x1, y1) = match &self.previous {
            None => (0, 0, w, h),
            Some(before) => changed(before, indices, w)
                // Nothing changed: one transparent pixel carries the frame's delay.
                .unwrap_or((0, 0, 1, 1)),
        };
        let mut pixels = Vec::with_capacity((x1 - x0) * (y1 - y0));
        for y in y0..y1 {
            let row = &indices[y * w + x0..y * w + x1];
            match &self.previous {
                None => pixels.extend_from_slice(row),
                Some(before) => {
                    let old = &before[y * w + x0..y * w + x1];
                    pixels.extend(
                        row.iter()
                            .zip(old)
                            .map(|(&new, &old)| if new == old { self.transparent } else { new }),
                    );
                }
            }
        }
        // Sizes are within the GIF's u16 canvas, checked above.
        let frame = gif::Frame {
            left: x0 as u16,
            top: y0 as u16,
            width: (x1 - x0) as u16,
            height: (y1 - y0) as u16,
            delay: self.delay_cs,
            // Kept under the next frame, which draws only what changed.
            dispose: gif::DisposalMethod::Keep,
            transparent: Some(self.transparent),
            buffer: std::borrow::Cow::Owned(pixels),
            ..gif::Frame::default()
        };
        self.encoder.write_frame(&frame).map_err(encoding)?;
        match &mut self.previous {
            Some(before) => before.copy_from_slice(indices),
            None => self.previous = Some(indices.to_vec()),
        }
        Ok(())
    }

    /// Ends the GIF and returns its writer.
    pub fn finish(self) -> io::Result<W> {
        let mut out = self.encoder.into_inner()?;
        out.flush()?;
        Ok(out)
    }
}

/// The rectangle (left, top, right, bottom; exclusive) where two frames `w` pixels
/// wide differ, None where they do not.
fn changed(a: &[u8], b: &[u8], w: usize) -> Option<(usize, usize, usize, usize)> {
    let rows = a.chunks_exact(w).zip(b.chunks_exact(w)).enumerate();
    let mut found: Option<(usize, usize, usize, usize)> = None;
    for (y, (ra, rb)) in rows {
        let Some(first) = ra.iter().zip(rb).position(|(p, q)| p != q) else {
            continue;
        };
        let last = w - ra
            .iter()
            .zip(rb)
            .rev()
            .position(|(p, q)| p != q)
            .unwrap_or(0);
        found = Some(match found {
            None => (first, y, last, y + 1),
            Some((x0, y0, x1, _)) => (x0.min(first), y0, x1.max(last), y + 1),
        });
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Decodes `bytes` with the `gif` crate and composes each frame on the one before:
    /// the frames as a viewer shows them, as palette colours.
    fn shown(bytes: &[u8]) -> (Vec<Vec<Rgb>>, Vec<u16>) {
        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::Indexed);
        let mut decoder = options.read_info(bytes).expect("a GIF");
        let (w, h) = (usize::from(decoder.width()), usize::from(decoder.height()));
        let palette: Vec<Rgb> = decoder
            .global_palette()
            .expect("a global palette")
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        let mut canvas = vec![[0, 0, 0]; w * h];
        let (mut frames, mut delays) = (Vec::new(), Vec::new());
        while let Some(frame) = decoder.read_next_frame().expect("a frame") {
            let (fw, fh) = (usize::from(frame.width), usize::from(frame.height));
            for y in 0..fh {
                for x in 0..fw {
                    let index = frame.buffer[y * fw + x];
                    if Some(index) != frame.transparent {
                        let at = (usize::from(frame.top) + y) * w + usize::from(frame.left) + x;
                        canvas[at] = palette[usize::from(index)];
                    }
                }
            }
            frames.push(canvas.clone());
            delays.push(frame.delay);
        }
        (frames, delays)
    }

    /// A frame of `w` x `h` pixels: a white background with a coloured square at `at`
    /// and a grey ramp of `ramp` colours along the top row.
    fn picture(w: usize, h: usize, at: (usize, usize), ramp: usize) -> Vec<u8> {
        let mut rgb = vec![255u8; 3 * w * h];
        for y in at.1..(at.1 + 10).min(h) {
            for x in at.0..(at.0 + 10).min(w) {
                rgb[3 * (y * w + x)..3 * (y * w + x) + 3].copy_from_slice(&[214, 39, 40]);
            }
        }
        for x in 0..ramp.min(w) {
            let v = (x * 255 / ramp.max(1)) as u8;
            rgb[3 * x..3 * x + 3].copy_from_slice(&[v, v, v]);
        }
        rgb
    }

    fn colours(rgb: &[u8]) -> Vec<Rgb> {
        rgb.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect()
    }

    #[test]
    fn frames_decode_as_they_were_drawn() {
        let (w, h) = (300, 200);
        let pictures: Vec<Vec<u8>> = (0..6)
            .map(|k| picture(w, h, (20 + 30 * k, 40 + 5 * k), 40))
            .chain(std::iter::once(picture(w, h, (170, 65), 40)))
            .collect();
        let mut palette = Palette::from_samples(pictures.iter().map(Vec::as_slice));
        let mut gif =
            GifWriter::new(Vec::new(), (w as u16, h as u16), &palette, 10).expect("header written");
        let mut indices = Vec::new();
        for rgb in &pictures {
            palette.map(rgb, &mut indices);
            gif.frame(&indices).expect("frame written");
        }
        let bytes = gif.finish().expect("finished");
        let (frames, delays) = shown(&bytes);
        assert_eq!(frames.len(), pictures.len());
        assert!(delays.iter().all(|&d| d == 10), "{delays:?}");
        // Few colours: every frame comes back exactly (the last repeats the one
        // before: a frame that changes nothing).
        for (k, (frame, rgb)) in frames.iter().zip(&pictures).enumerate() {
            assert!(*frame == colours(rgb), "frame {k} differs");
        }
    }

    #[test]
    fn a_long_frame_fills_the_code_table_and_starts_it_again() {
        // Noise: every pixel a new string, so the table fills (4096 codes) many times.
        let (w, h) = (256, 256);
        let mut state = 12345u32;
        let rgb: Vec<u8> = (0..w * h)
            .flat_map(|_| {
                state = state.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                let v = ((state >> 16) % 200) as u8;
                [v, v, v]
            })
            .collect();
        let mut palette = Palette::from_samples([rgb.as_slice()]);
        assert_eq!(palette.colours().len(), 200);
        let mut gif = GifWriter::new(Vec::new(), (w as u16, h as u16), &palette, 5).unwrap();
        let mut indices = Vec::new();
        palette.map(&rgb, &mut indices);
        gif.frame(&indices).unwrap();
        let (frames, _) = shown(&gif.finish().unwrap());
        assert!(frames[0] == colours(&rgb));
    }

    #[test]
    fn more_colours_than_a_table_holds_go_to_the_nearest_kept() {
        // 255 colours of two pixels each, and blends of one pixel each one step of red
        // from one of them.
        let frequent = |k: u32| [(k % 16 * 16) as u8, (k / 16 * 16) as u8, 100];
        let mut rgb: Vec<u8> = (0..255)
            .flat_map(|k| [frequent(k), frequent(k)])
            .flatten()
            .collect();
        let blends: Vec<Rgb> = (0..40)
            .map(|k| {
                let [r, g, b] = frequent(k * 6);
                [r + 1, g, b]
            })
            .collect();
        rgb.extend(blends.iter().flatten());
        let mut palette = Palette::from_samples([rgb.as_slice()]);
        assert_eq!(palette.colours().len(), MAX_COLOURS - 1);
        for (k, &blend) in blends.iter().enumerate() {
            let i = palette.index_of(blend);
            assert_eq!(palette.colours()[usize::from(i)], frequent(k as u32 * 6));
        }
    }

    #[test]
    fn a_frame_of_the_wrong_size_is_refused() {
        let palette = Palette::from_samples([[255u8, 255, 255].as_slice()]);
        let mut gif = GifWriter::new(Vec::new(), (4, 4), &palette, 10).unwrap();
        assert!(gif.frame(&[0; 15]).is_err());
    }
}
