//! Where in a grey frame the board can be: the ChESS corner response, the costliest step of board
//! detection, is only worth computing where the image has black-and-white contrast.
//!
//! The frame is cut into [`BLOCK_PX`] blocks; a block is *strong* when its grey range reaches
//! [`STRONG_FRACTION`] of the strongest block's range (and at least [`MIN_STRONG_RANGE`] levels):
//! a printed board under any light is the highest-contrast thing on a table, and every chessboard
//! corner lies in a block whose range is the full black-to-white contrast. Touching strong blocks
//! (8-connected: the square edges of a board form one net) form clusters; a board is a cluster of at least [`MIN_CLUSTER_BLOCKS`] blocks,
//! while a specular highlight or an edge of another object is a small one. The region of interest
//! is the bounding box of the board-sized clusters (all of them: the arm may cut the board in
//! two) grown by [`MARGIN_PX`] (the ChESS ring, the marker cells round the outermost corners, and
//! blur). When it covers most of the frame the whole frame is used.

use image::GrayImage;

/// Side of the contrast blocks, pixels (smaller than a board square at any usable distance).
pub const BLOCK_PX: u32 = 16;
/// A block is strong when its grey range is at least this fraction of the strongest block's.
pub const STRONG_FRACTION: f64 = 0.5;
/// A strong block has at least this grey range (8-bit levels); a frame without one has no board.
pub const MIN_STRONG_RANGE: u8 = 40;
/// Strong blocks in the smallest cluster that can be a board: the fewest corners a pose needs
/// (2 × 3) span at least 3 × 4 squares, six blocks or more even at 10 px per square.
pub const MIN_CLUSTER_BLOCKS: usize = 6;
/// Growth of the box of strong blocks on every side, pixels.
pub const MARGIN_PX: u32 = 32;
/// A box covering more than this fraction of the frame is not worth cropping to.
pub const MAX_CROP_FRACTION: f64 = 0.7;

/// A rectangle of a frame, pixels: `[x0, x0 + width) × [y0, y0 + height)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    /// Left column.
    pub x0: u32,
    /// Top row.
    pub y0: u32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

/// The region of `image` that can hold the board, or `None` when the whole frame should be searched
/// (the box would cover most of it, or no block has board-like contrast).
pub fn board_region(image: &GrayImage) -> Option<Region> {
    let (w, h) = image.dimensions();
    let (bw, bh) = (w.div_ceil(BLOCK_PX), h.div_ceil(BLOCK_PX));
    if bw == 0 || bh == 0 {
        return None;
    }
    let mut lo = vec![u8::MAX; (bw * bh) as usize];
    let mut hi = vec![0u8; (bw * bh) as usize];
    for (y, row) in image.as_raw().chunks_exact(w as usize).enumerate() {
        let by = y as u32 / BLOCK_PX;
        for (bx, cells) in row.chunks(BLOCK_PX as usize).enumerate() {
            let k = (by * bw) as usize + bx;
            let (mut l, mut u) = (lo[k], hi[k]);
            for &v in cells {
                l = l.min(v);
                u = u.max(v);
            }
            lo[k] = l;
            hi[k] = u;
        }
    }
    let ranges: Vec<u8> = lo
        .iter()
        .zip(&hi)
        .map(|(l, u)| u.saturating_sub(*l))
        .collect();
    let strongest = ranges.iter().copied().max().unwrap_or(0);
    if strongest < MIN_STRONG_RANGE {
        return None;
    }
    let threshold = (f64::from(strongest) * STRONG_FRACTION).max(f64::from(MIN_STRONG_RANGE));
    let strong: Vec<bool> = ranges.iter().map(|&r| f64::from(r) >= threshold).collect();
    let (x0, y0, x1, y1) = board_sized_box(&strong, bw as usize, bh as usize)?;
    let (x0, y0, x1, y1) = (x0 as u32, y0 as u32, x1 as u32, y1 as u32);
    let px0 = (x0 * BLOCK_PX).saturating_sub(MARGIN_PX);
    let py0 = (y0 * BLOCK_PX).saturating_sub(MARGIN_PX);
    let px1 = ((x1 + 1) * BLOCK_PX + MARGIN_PX).min(w);
    let py1 = ((y1 + 1) * BLOCK_PX + MARGIN_PX).min(h);
    let region = Region {
        x0: px0,
        y0: py0,
        width: px1.saturating_sub(px0),
        height: py1.saturating_sub(py0),
    };
    let fraction =
        f64::from(region.width) * f64::from(region.height) / (f64::from(w) * f64::from(h));
    (fraction <= MAX_CROP_FRACTION && region.width > 0 && region.height > 0).then_some(region)
}

/// Bounding box `(x0, y0, x1, y1)` (inclusive, in blocks) of the strong blocks in clusters of at
/// least [`MIN_CLUSTER_BLOCKS`]; touching strong blocks (8-connected) are one cluster.
fn board_sized_box(strong: &[bool], bw: usize, bh: usize) -> Option<(usize, usize, usize, usize)> {
    let mut label = vec![usize::MAX; strong.len()];
    let mut stack = Vec::new();
    let mut best: Option<(usize, usize, usize, usize)> = None;
    for start in 0..strong.len() {
        if !strong[start] || label[start] != usize::MAX {
            continue;
        }
        label[start] = start;
        stack.push(start);
        let mut members = Vec::new();
        while let Some(k) = stack.pop() {
            members.push(k);
            let (x, y) = (k % bw, k / bw);
            for ny in y.saturating_sub(1)..(y + 2).min(bh) {
                for nx in x.saturating_sub(1)..(x + 2).min(bw) {
                    let j = ny * bw + nx;
                    if strong[j] && label[j] == usize::MAX {
                        label[j] = start;
                        stack.push(j);
                    }
                }
            }
        }
        if members.len() < MIN_CLUSTER_BLOCKS {
            continue;
        }
        for k in members {
            let (x, y) = (k % bw, k / bw);
            best = Some(match best {
                None => (x, y, x, y),
                Some((a, b, c, d)) => (a.min(x), b.min(y), c.max(x), d.max(y)),
            });
        }
    }
    best
}

/// The pixels of `region` as their own image.
pub fn crop(image: &GrayImage, region: Region) -> GrayImage {
    image::imageops::crop_imm(image, region.x0, region.y0, region.width, region.height).to_image()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 160 × 120 px checker patch (20 px squares) at (200, 300) on a grey 640 × 480 image.
    fn checker_patch() -> GrayImage {
        let mut image = GrayImage::from_pixel(640, 480, image::Luma([120]));
        for y in 300..420 {
            for x in 200..360 {
                let v = if (x / 20 + y / 20) % 2 == 0 { 20 } else { 230 };
                image.put_pixel(x, y, image::Luma([v]));
            }
        }
        image
    }

    #[test]
    fn a_checker_patch_on_grey_gives_its_box_grown_by_the_margin() {
        let image = checker_patch();
        let r = board_region(&image).expect("a region");
        assert!(r.x0 <= 200 - MARGIN_PX && r.y0 <= 300 - MARGIN_PX, "{r:?}");
        assert!(
            r.x0 + r.width >= 360 + MARGIN_PX && r.y0 + r.height >= 420 + MARGIN_PX,
            "{r:?}"
        );
        assert!(r.width < 300 && r.height < 250, "{r:?}");
        assert_eq!(crop(&image, r).dimensions(), (r.width, r.height));
    }

    #[test]
    fn small_bright_spots_away_from_the_board_do_not_grow_the_region() {
        let mut image = checker_patch();
        for (cx, cy) in [(500, 60), (80, 100), (560, 200)] {
            for y in cy..cy + 5 {
                for x in cx..cx + 5 {
                    image.put_pixel(x, y, image::Luma([255]));
                }
            }
        }
        let r = board_region(&image).expect("a region");
        assert!(
            r.x0 >= 200 - MARGIN_PX - BLOCK_PX && r.y0 >= 300 - MARGIN_PX - BLOCK_PX,
            "{r:?}"
        );
        assert!(r.x0 + r.width <= 360 + MARGIN_PX + BLOCK_PX, "{r:?}");
    }

    #[test]
    fn flat_or_everywhere_busy_frames_are_searched_whole() {
        assert_eq!(
            board_region(&GrayImage::from_pixel(640, 480, image::Luma([90]))),
            None
        );
        let busy = GrayImage::from_fn(640, 480, |x, y| {
            image::Luma([if (x / 8 + y / 8) % 2 == 0 { 0 } else { 255 }])
        });
        assert_eq!(board_region(&busy), None);
    }
}
