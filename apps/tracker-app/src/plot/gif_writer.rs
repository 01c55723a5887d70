//! An animated GIF written frame by frame from RGB buffers, each frame only the
//! rectangle that changed since the one before (the rest left transparent), on one
//! palette for the whole animation.
//!
//! Plotters' own GIF backend encodes every frame whole, each with a palette of its
//! own (a quantiser run per frame when a frame has more than 256 colours): the
//! default run's 267 frames of 720 pixels took 6.9 MB and 15 s that way, 1.1 MB and
//! 1.5 s this way. The format is GIF89a: a global colour table, the looping
//! extension, and per frame a graphic control extension (its delay; kept, not
//! disposed; one transparent index) and the LZW-compressed indices of its rectangle.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::io::{self, Write};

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
    index: HashMap<Rgb, u8, BuildHasherDefault<Fnv>>,
}

impl Palette {
    /// The palette of the frames `samples` (RGB, three bytes a pixel): their most
    /// frequent colours, at most `MAX_COLOURS - 1` (one index is transparency).
    pub fn from_samples<'a>(samples: impl IntoIterator<Item = &'a [u8]>) -> Self {
        let mut counts: HashMap<Rgb, u64, BuildHasherDefault<Fnv>> = HashMap::default();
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

/// Writes an animated GIF, frame by frame.
pub struct GifWriter<W: Write> {
    out: W,
    size: (u16, u16),
    /// Bits of an index: the colour table holds `1 << bits` colours.
    bits: u8,
    transparent: u8,
    delay_cs: u16,
    previous: Option<Vec<u8>>,
}

impl<W: Write> GifWriter<W> {
    /// Starts a GIF of `size` pixels in `palette`'s colours, looping forever, each
    /// frame shown `delay_cs` hundredths of a second.
    pub fn new(mut out: W, size: (u16, u16), palette: &Palette, delay_cs: u16) -> io::Result<Self> {
        // One more entry than the colours, for transparency; at least four.
        let colours = palette.colours();
        let entries = (colours.len() + 1).next_power_of_two().max(4);
        let bits = entries.trailing_zeros() as u8;
        out.write_all(b"GIF89a")?;
        out.write_all(&size.0.to_le_bytes())?;
        out.write_all(&size.1.to_le_bytes())?;
        // A global colour table of 2^bits entries, colour resolution 8 bits.
        out.write_all(&[0x80 | 0x70 | (bits - 1), 0, 0])?;
        for k in 0..entries {
            out.write_all(colours.get(k).unwrap_or(&[0, 0, 0]))?;
        }
        // NETSCAPE2.0: loop forever.
        out.write_all(&[0x21, 0xFF, 0x0B])?;
        out.write_all(b"NETSCAPE2.0")?;
        out.write_all(&[0x03, 0x01, 0x00, 0x00, 0x00])?;
        Ok(Self {
            out,
            size,
            bits,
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
        let [d0, d1] = self.delay_cs.to_le_bytes();
        // Graphic control: kept under the next frame (disposal 1), transparency on.
        self.out
            .write_all(&[0x21, 0xF9, 0x04, 0x05, d0, d1, self.transparent, 0x00])?;
        self.out.write_all(&[0x2C])?;
        for v in [x0, y0, x1 - x0, y1 - y0] {
            self.out.write_all(&(v as u16).to_le_bytes())?;
        }
        self.out.write_all(&[0x00])?;
        let min_code_size = self.bits.max(2);
        self.out.write_all(&[min_code_size])?;
        let data = lzw(&pixels, min_code_size);
        for block in data.chunks(255) {
            self.out.write_all(&[block.len() as u8])?;
            self.out.write_all(block)?;
        }
        self.out.write_all(&[0x00])?;
        match &mut self.previous {
            Some(before) => before.copy_from_slice(indices),
            None => self.previous = Some(indices.to_vec()),
        }
        Ok(())
    }

    /// Ends the GIF and returns its writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.write_all(&[0x3B])?;
        self.out.flush()?;
        Ok(self.out)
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

/// The largest code GIF's LZW has: codes are at most 12 bits.
const MAX_CODE: u16 = 4095;

/// `pixels` compressed as GIF's variable-length LZW with `min_code_size`-bit
/// indices: a clear code first, the table started afresh when full, an end code last.
fn lzw(pixels: &[u8], min_code_size: u8) -> Vec<u8> {
    let clear: u16 = 1 << min_code_size;
    let end = clear + 1;
    let mut bits = BitWriter::default();
    let mut table: HashMap<u32, u16, BuildHasherDefault<Fnv>> = HashMap::default();
    let mut size = min_code_size + 1;
    let mut next = end + 1;
    bits.put(clear, size);
    let mut pixels = pixels.iter().copied();
    let Some(first) = pixels.next() else {
        bits.put(end, size);
        return bits.finish();
    };
    let mut prefix = u16::from(first);
    for k in pixels {
        let key = (u32::from(prefix) << 8) | u32::from(k);
        if let Some(&code) = table.get(&key) {
            prefix = code;
            continue;
        }
        bits.put(prefix, size);
        // The decoder adds its entry a code later: it widens its codes after the
        // code that follows the table's reaching 2^size entries, as this does.
        if next == 1 << size && size < 12 {
            size += 1;
        }
        if next <= MAX_CODE {
            table.insert(key, next);
            next += 1;
        } else {
            bits.put(clear, size);
            table.clear();
            size = min_code_size + 1;
            next = end + 1;
        }
        prefix = u16::from(k);
    }
    bits.put(prefix, size);
    if next == 1 << size && size < 12 {
        size += 1;
    }
    bits.put(end, size);
    bits.finish()
}

/// Codes packed least significant bit first, as GIF has them.
#[derive(Default)]
struct BitWriter {
    bytes: Vec<u8>,
    acc: u32,
    held: u8,
}

impl BitWriter {
    fn put(&mut self, code: u16, size: u8) {
        self.acc |= u32::from(code) << self.held;
        self.held += size;
        while self.held >= 8 {
            self.bytes.push(self.acc as u8);
            self.acc >>= 8;
            self.held -= 8;
        }
    }

    fn finish(mut self) -> Vec<u8> {
        if self.held > 0 {
            self.bytes.push(self.acc as u8);
        }
        self.bytes
    }
}

/// FNV-1a: a fast hash for the small keys of the palette's and the LZW's tables.
pub struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Hasher for Fnv {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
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
