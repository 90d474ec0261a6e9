"""Independent webcam frames with exact ground truth, made without any armcal code.

A different renderer from armcal's (`crates/armcal-sim/src/render`): the board is OpenCV's own
`CharucoBoard.generateImage`, warped through the camera model by ray casting (pixels undistorted by
`cv2.undistortPointsIter`); the spheres are shaded analytically with another lighting model
(Oren–Nayar diffuse, a GGX highlight, a soft key light with soft shadows and a sky/ground
hemisphere, all in linear light, then the sRGB curve); a grey arm of capsules hides part of the
board and casts its shadow on it; a dark pattern plate sits under the spheres. The camera then
adds what a webcam does: auto-exposure, a warm white balance, vignetting, defocus, motion blur of
the moving arm (the pattern rendered at sub-poses along its motion and averaged), shot and read
noise, and JPEG by libjpeg-turbo (OpenCV) or Pillow at a chosen quality and chroma subsampling.

Ground truth per frame (`truth.json`): `camera_from_board`, `camera_from_pattern` (rotation matrix,
translation m), the sphere centres' projections, each sphere's visible fraction and fraction inside
the image, the ChArUco corners that are visible (with ids), and OpenCV's own `CharucoDetector`
corners and pose on the frame (for the corner-for-corner comparison).

Usage (venv from tools/opencv/setup.sh, plus Pillow):
  tools/.venv/bin/python tools/independent_frames/make_frames.py fixture   # the committed set
  tools/.venv/bin/python tools/independent_frames/make_frames.py random N [out_dir] [seed]
"""
import io
import json
import math
import pathlib
import sys

import cv2
import numpy as np
from PIL import Image

ROOT = pathlib.Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "crates/armcal-vision/tests/fixtures/independent"
W, H = 640, 480
K = np.array([[657.59, 0, 316.50], [0, 660.95, 227.61], [0, 0, 1.0]])
DIST = np.array([-0.12, 0.06, 0.0008, -0.0005, 0.0])
SQUARES = (8, 6)
SQUARE_M, MARKER_M = 0.03, 0.022
DICTIONARY = cv2.aruco.DICT_4X4_50
CENTRES_MM = np.array([[0, 0, 0], [47, -3, 10], [-1, 51, 22], [-44, -30, 34], [35, 54, 46]], float)
RADIUS_M = 0.010
SS = 2  # samples per pixel side
TEX_PX_PER_M = 4000  # board texture resolution (4 px per mm)


def rot_rpy(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = map(lambda f: f, (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                                               math.cos(yaw), math.sin(yaw)))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def iso(r, t):
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, t
    return m


def look_at(eye, target):
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return iso(np.stack([x, y, z], axis=1), eye)  # world_from_camera


WORLD_FROM_CAMERA = look_at(np.array([0.16, -0.58, 0.42]), np.array([0.17, -0.14, 0.03]))
CAMERA_FROM_WORLD = np.linalg.inv(WORLD_FROM_CAMERA)
WORLD_FROM_BOARD = iso(rot_rpy(math.pi, 0, 0), np.array([0.06, -0.12, 0.0]))


def board_texture():
    board = cv2.aruco.CharucoBoard(SQUARES, SQUARE_M, MARKER_M, cv2.aruco.getPredefinedDictionary(DICTIONARY))
    size = (int(SQUARES[0] * SQUARE_M * TEX_PX_PER_M), int(SQUARES[1] * SQUARE_M * TEX_PX_PER_M))
    img = board.generateImage(size, marginSize=0, borderBits=1)
    return board, img.astype(np.float32) / 255.0


def pixel_rays(ss):
    """Unit rays (camera frame) of ss×ss samples per pixel, shape (H*ss, W*ss, 3)."""
    offs = (np.arange(ss) + 0.5) / ss - 0.5
    xs = (np.arange(W)[:, None] + offs[None, :]).ravel()
    ys = (np.arange(H)[:, None] + offs[None, :]).ravel()
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1).astype(np.float64).reshape(-1, 1, 2)
    und = cv2.undistortPointsIter(pts, K, DIST, None, None,
                                  (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 60, 1e-12)).reshape(-1, 2)
    d = np.concatenate([und, np.ones((len(und), 1))], axis=1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d.reshape(H * ss, W * ss, 3)


def ray_spheres(d, centres, r):
    """Nearest hit distance per ray over spheres (camera at origin); inf where none; and which."""
    best = np.full(d.shape[:-1], np.inf)
    which = np.full(d.shape[:-1], -1)
    for i, c in enumerate(centres):
        b = d @ c
        disc = b * b - (c @ c - r * r)
        t = np.where(disc > 0, b - np.sqrt(np.maximum(disc, 0)), np.inf)
        t = np.where(t > 1e-6, t, np.inf)
        closer = t < best
        best = np.where(closer, t, best)
        which = np.where(closer, i, which)
    return best, which


def ray_capsule(o, d, a, b, r):
    """Hit distance of rays o + t·d (d unit) with a capsule; inf where none. o broadcastable."""
    ba = b - a
    oa = o - a
    baba = ba @ ba
    bard = d @ ba
    baoa = oa @ ba
    rdoa = np.sum(d * oa, axis=-1)
    oaoa = np.sum(oa * oa, axis=-1)
    qa = baba - bard * bard
    qb = baba * rdoa - baoa * bard
    qc = baba * oaoa - baoa * baoa - r * r * baba
    h = qb * qb - qa * qc
    out = np.full(h.shape, np.inf)
    ok = h >= 0
    t = (-qb - np.sqrt(np.maximum(h, 0))) / np.where(qa != 0, qa, 1e-30)
    y = baoa + t * bard
    body = ok & (y > 0) & (y < baba) & (t > 1e-6)
    out = np.where(body, t, out)
    for end in (a, b):
        oc = o - end
        bb = np.sum(d * oc, axis=-1)
        cc = np.sum(oc * oc, axis=-1) - r * r
        hh = bb * bb - cc
        tt = -bb - np.sqrt(np.maximum(hh, 0))
        cap = ok & ~body & (hh >= 0) & (tt > 1e-6)
        out = np.where(cap & (tt < out), tt, out)
    return out


def capsule_normal(p, a, b):
    ba = b - a
    h = np.clip(((p - a) @ ba) / (ba @ ba), 0, 1)
    n = p - (a + h[..., None] * ba)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


class Scene:
    def __init__(self, world_from_pattern, arm_points, light_dir, plate=True):
        self.world_from_pattern = world_from_pattern
        self.arm = [np.array(p, float) for p in arm_points]
        self.light = np.array(light_dir, float) / np.linalg.norm(light_dir)
        self.plate = plate

    def centres_world(self, wfp=None):
        wfp = self.world_from_pattern if wfp is None else wfp
        return (wfp[:3, :3] @ (CENTRES_MM.T * 1e-3)).T + wfp[:3, 3]


def occluders_hit(o, d, scene, wfp, skip_plate=False):
    """Nearest hit of the arm, the spheres and the plate along rays from o (world frame)."""
    t = np.full(d.shape[:-1], np.inf)
    for a, b in zip(scene.arm[:-1], scene.arm[1:]):
        t = np.minimum(t, ray_capsule(o, d, a, b, 0.014))
    for c in scene.centres_world(wfp):
        oc = o - c
        bb = np.sum(d * oc, axis=-1)
        hh = bb * bb - (np.sum(oc * oc, axis=-1) - RADIUS_M ** 2)
        tt = -bb - np.sqrt(np.maximum(hh, 0))
        t = np.where((hh >= 0) & (tt > 1e-6) & (tt < t), tt, t)
    if scene.plate and not skip_plate:
        n = wfp[:3, 2]
        p0 = wfp[:3, 3] - n * 0.012
        den = d @ n
        tt = ((p0 - o) @ n) / np.where(np.abs(den) > 1e-12, den, 1e-12)
        q = o + tt[..., None] * d - p0
        inside = np.linalg.norm(q, axis=-1) < 0.06
        t = np.where(inside & (tt > 1e-6) & (tt < t), tt, t)
    return t


def render_linear(scene, rays, tex, wfp=None, rng=None):
    """Linear RGB radiance per sample (camera rays `rays`), and which pattern sphere is seen (-1 none)."""
    wfp = scene.world_from_pattern if wfp is None else wfp
    rw = WORLD_FROM_CAMERA[:3, :3]
    eye = WORLD_FROM_CAMERA[:3, 3]
    d = rays @ rw.T  # world-frame directions
    shape = d.shape[:-1]
    # Table plane z = 0.
    tz = np.where(d[..., 2] < -1e-9, -eye[2] / np.where(d[..., 2] != 0, d[..., 2], -1), np.inf)
    # Spheres.
    cw = scene.centres_world(wfp)
    ts, which = ray_spheres(d, cw - eye, RADIUS_M)
    # Arm capsules.
    ta = np.full(shape, np.inf)
    seg = np.full(shape, -1)
    for k, (a, b) in enumerate(zip(scene.arm[:-1], scene.arm[1:])):
        t = ray_capsule(eye, d, a, b, 0.014)
        closer = t < ta
        ta, seg = np.where(closer, t, ta), np.where(closer, k, seg)
    # Plate (disc of radius 60 mm, 12 mm under the pattern origin).
    n_plate = wfp[:3, 2]
    p0 = wfp[:3, 3] - n_plate * 0.012
    den = d @ n_plate
    tp = ((p0 - eye) @ n_plate) / np.where(np.abs(den) > 1e-12, den, 1e-12)
    q = eye + tp[..., None] * d - p0
    tp = np.where((np.linalg.norm(q, axis=-1) < 0.06) & (tp > 0) & scene.plate, tp, np.inf)
    t_all = np.stack([tz, ts, ta, tp])
    kind = np.argmin(t_all, axis=0)
    t = np.min(t_all, axis=0)
    p = eye + t[..., None] * d
    n = np.zeros(shape + (3,))
    albedo = np.zeros(shape + (3,))
    # Table / board.
    tab = kind == 0
    bfw = np.linalg.inv(WORLD_FROM_BOARD)
    pb = p @ bfw[:3, :3].T + bfw[:3, 3]
    u, v = pb[..., 0] * TEX_PX_PER_M - 0.5, pb[..., 1] * TEX_PX_PER_M - 0.5
    on_board = tab & (pb[..., 0] >= 0) & (pb[..., 1] >= 0) & (pb[..., 0] < SQUARES[0] * SQUARE_M) & (
        pb[..., 1] < SQUARES[1] * SQUARE_M)
    g = cv2.remap(tex, u.astype(np.float32), v.astype(np.float32), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    board_alb = 0.03 + 0.82 * g
    wood = 0.36 + 0.05 * np.sin(p[..., 0] * 180 + 3 * np.sin(p[..., 1] * 40)) + 0.02 * np.sin(p[..., 1] * 700)
    table_rgb = np.stack([wood * 1.05, wood * 0.92, wood * 0.78], axis=-1)
    albedo = np.where(on_board[..., None], board_alb[..., None].repeat(3, -1), np.where(tab[..., None], table_rgb, albedo))
    n = np.where(tab[..., None], np.array([0, 0, 1.0]), n)
    sph = kind == 1
    cidx = np.clip(which, 0, len(cw) - 1)
    ns = p - cw[cidx]
    ns /= np.maximum(np.linalg.norm(ns, axis=-1, keepdims=True), 1e-12)
    n = np.where(sph[..., None], ns, n)
    albedo = np.where(sph[..., None], np.array([0.90, 0.33, 0.04]), albedo)
    arm = kind == 2
    na = np.zeros(shape + (3,))
    for k, (a, b) in enumerate(zip(scene.arm[:-1], scene.arm[1:])):
        na = np.where((seg == k)[..., None], capsule_normal(p, a, b), na)
    n = np.where(arm[..., None], na, n)
    albedo = np.where(arm[..., None], np.array([0.30, 0.31, 0.33]), albedo)
    pl = kind == 3
    n = np.where(pl[..., None], np.sign(-(d @ n_plate))[..., None] * n_plate, n)
    albedo = np.where(pl[..., None], np.array([0.08, 0.08, 0.09]), albedo)
    # Soft key light: visibility averaged over a few directions in a cone.
    L = scene.light
    basis = np.linalg.svd(np.stack([L, L, L]))[2][1:]
    offs = [(0, 0), (1, 0), (-0.5, 0.87), (-0.5, -0.87)]
    vis = np.zeros(shape)
    need = np.isfinite(t)
    origin = (p + n * 1e-5)[need]
    for ox, oy in offs:
        ld = L + 0.05 * (ox * basis[0] + oy * basis[1])
        ld /= np.linalg.norm(ld)
        th = occluders_hit(origin, np.broadcast_to(ld, origin.shape), scene, wfp)
        vis[need] += np.where(np.isfinite(th), 0.0, 1.0)
    vis /= len(offs)
    ndl = np.clip(np.sum(n * L, axis=-1), 0, None)
    vdir = -d
    # Oren–Nayar (sigma 0.3) on the spheres, Lambert elsewhere.
    s2 = 0.09
    A, B = 1 - 0.5 * s2 / (s2 + 0.33), 0.45 * s2 / (s2 + 0.09)
    ndv = np.clip(np.sum(n * vdir, axis=-1), 1e-4, 1)
    th_i, th_r = np.arccos(np.clip(ndl, 0, 1)), np.arccos(ndv)
    lp = L - n * ndl[..., None]
    vp = vdir - n * ndv[..., None]
    cosphi = np.clip(np.sum(lp * vp, axis=-1) / np.maximum(
        np.linalg.norm(lp, axis=-1) * np.linalg.norm(vp, axis=-1), 1e-9), 0, None)
    on = A + B * cosphi * np.sin(np.maximum(th_i, th_r)) * np.tan(np.minimum(th_i, th_r))
    diffuse = ndl * np.where(sph, on, 1.0)
    key = np.array([1.0, 0.93, 0.82]) * 2.4
    up = n[..., 2]
    hemi = (np.array([0.55, 0.62, 0.75])[None, None] * (0.5 + 0.5 * up)[..., None]
            + np.array([0.30, 0.27, 0.22])[None, None] * (0.5 - 0.5 * up)[..., None])
    rad = albedo * (key * (diffuse * vis)[..., None] + hemi)
    # GGX highlight on the spheres (roughness 0.25).
    hv = L + vdir
    hv /= np.linalg.norm(hv, axis=-1, keepdims=True)
    ndh = np.clip(np.sum(n * hv, axis=-1), 0, 1)
    a2 = 0.25 ** 4
    dterm = a2 / (math.pi * (ndh * ndh * (a2 - 1) + 1) ** 2)
    spec = 0.04 * dterm * ndl / (4 * ndv) * vis
    rad = rad + np.where(sph, spec, 0)[..., None] * key
    rad = np.where(np.isfinite(t)[..., None], rad, 0.0)
    return rad, np.where(sph, which, -1)


def downsample(img, ss):
    h, w = img.shape[0] // ss, img.shape[1] // ss
    return img.reshape(h, ss, w, ss, -1).mean(axis=(1, 3))


def srgb(x):
    x = np.clip(x, 0, 1)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def camera_effects(rad, cond, rng):
    img = rad.copy()
    if cond.get("defocus", 0) > 0:
        img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), cond["defocus"]).astype(np.float64)
    yy, xx = np.mgrid[0:H, 0:W]
    r2 = ((xx - K[0, 2]) / K[0, 0]) ** 2 + ((yy - K[1, 2]) / K[1, 1]) ** 2
    # Vignetting: cos^4-like fall-off, scaled by the condition's strength.
    img *= ((1.0 / (1.0 + r2)) ** (2 * cond.get("vignetting", 0.0)))[..., None]
    # Auto-exposure: the mean luminance is driven to a target (a webcam's AE), with an error.
    lum = img @ np.array([0.2126, 0.7152, 0.0722])
    gain = cond.get("ae_target", 0.18) / max(lum.mean(), 1e-6)
    img *= gain
    img *= np.array(cond.get("white_balance", [1.0, 1.0, 1.0]))
    # Shot + read noise in the linear domain (full well 1.0 = 4000 e-).
    full = cond.get("full_well_e", 4000.0)
    e = np.clip(img, 0, None) * full
    e = rng.poisson(e).astype(np.float64) + rng.normal(0, cond.get("read_noise_e", 6.0), e.shape)
    img = e / full
    return np.round(srgb(img) * 255).astype(np.uint8)


def encode(rgb, cond):
    fmt = cond.get("format", "png")
    if fmt == "png":
        ok, buf = cv2.imencode(".png", rgb[..., ::-1])
        return buf.tobytes(), "png"
    q = cond.get("quality", 85)
    sub = cond.get("subsampling", "420")
    if cond.get("encoder", "opencv") == "pillow":
        out = io.BytesIO()
        Image.fromarray(rgb).save(out, "JPEG", quality=q, subsampling={"444": 0, "422": 1, "420": 2}[sub])
        return out.getvalue(), "jpg"
    factor = {"420": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420, "422": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_422,
              "444": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444}[sub]
    ok, buf = cv2.imencode(".jpg", rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, q, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, factor])
    return buf.tobytes(), "jpg"


def project(points_world):
    cfw = CAMERA_FROM_WORLD
    rvec, _ = cv2.Rodrigues(cfw[:3, :3])
    px, _ = cv2.projectPoints(np.asarray(points_world, float).reshape(-1, 1, 3), rvec, cfw[:3, 3], K, DIST)
    return px.reshape(-1, 2)


def sphere_truth(scene, seen):
    """Per sphere: projection of the centre, fraction of its outline inside the image, visible fraction."""
    out = []
    eye = WORLD_FROM_CAMERA[:3, 3]
    cw = scene.centres_world()
    for i, c in enumerate(cw):
        v = c - eye
        dist = np.linalg.norm(v)
        v /= dist
        a = np.cross(v, [0, 0, 1.0])
        a /= np.linalg.norm(a)
        b = np.cross(v, a)
        rl = RADIUS_M * math.sqrt(dist ** 2 - RADIUS_M ** 2) / dist
        back = RADIUS_M ** 2 / dist
        ang = np.linspace(0, 2 * math.pi, 360, endpoint=False)
        limb = c - v * back + rl * (np.cos(ang)[:, None] * a + np.sin(ang)[:, None] * b)
        lp = project(limb)
        inside = np.mean((lp[:, 0] >= -0.5) & (lp[:, 0] <= W - 0.5) & (lp[:, 1] >= -0.5) & (lp[:, 1] <= H - 0.5))
        margin = float(min(lp[:, 0].min() + 0.5, lp[:, 1].min() + 0.5, W - 0.5 - lp[:, 0].max(), H - 0.5 - lp[:, 1].max()))
        out.append({"centre_px": [float(x) for x in project([c])[0]], "outline_inside_fraction": float(inside),
                    "border_margin_px": margin, "visible_px": int(np.sum(seen == i))})
    return out


def visible_corners(scene, board):
    corners = board.getChessboardCorners()
    ids, px = [], []
    eye = WORLD_FROM_CAMERA[:3, 3]
    for i, c in enumerate(corners):
        ok = True
        for dx, dy in [(0, 0), (0.25, 0.25), (-0.25, 0.25), (0.25, -0.25), (-0.25, -0.25)]:
            pb = np.array([c[0] + dx * SQUARE_M, c[1] + dy * SQUARE_M, 0.0])
            pw = WORLD_FROM_BOARD[:3, :3] @ pb + WORLD_FROM_BOARD[:3, 3]
            d = pw - eye
            dist = np.linalg.norm(d)
            t = occluders_hit(eye, (d / dist)[None], scene, scene.world_from_pattern)[0]
            if t < dist - 1e-6:
                ok = False
        pw = WORLD_FROM_BOARD[:3, :3] @ np.array(c, float) + WORLD_FROM_BOARD[:3, 3]
        p = project([pw])[0]
        if ok and 3 <= p[0] <= W - 4 and 3 <= p[1] <= H - 4:
            ids.append(i)
            px.append([float(p[0]), float(p[1])])
    return ids, px


def pose_json(m):
    return {"rotation": [[float(x) for x in row] for row in m[:3, :3]], "translation_m": [float(x) for x in m[:3, 3]]}


def opencv_board(gray, board):
    det = cv2.aruco.CharucoDetector(board)
    cc, ids, _, _ = det.detectBoard(gray)
    if ids is None or len(ids) < 4:
        return {"ids": [], "corners_px": [], "camera_from_board": None}
    obj, img = board.matchImagePoints(cc, ids)
    ok, r, t = cv2.solvePnP(obj, img, K, DIST)
    pose = None
    if ok:
        R, _ = cv2.Rodrigues(r)
        pose = pose_json(iso(R, t.ravel()))
    return {"ids": [int(i) for i in ids.ravel()], "corners_px": [[round(float(x), 4), round(float(y), 4)] for x, y in
                                                                  cc.reshape(-1, 2)], "camera_from_board": pose}


def pattern_pose(pos, roll, pitch, yaw):
    return iso(rot_rpy(roll, pitch, yaw), np.array(pos, float))


def arm_for(wfp, elbow_up=0.18):
    """A base → shoulder → elbow → wrist chain ending under the pattern plate."""
    wrist = wfp[:3, 3] - wfp[:3, 2] * 0.06
    shoulder = np.array([0.0, 0.0, 0.09])
    mid = 0.5 * (shoulder + wrist)
    elbow = mid + np.array([0, 0, elbow_up])
    return [np.array([0.0, 0.0, 0.0]), shoulder, elbow, wrist]


def render_frame(name, scene, cond, rays, tex, board, rng, out_dir):
    motion = cond.get("motion_m")  # world displacement of the pattern and arm during the exposure
    if motion is None:
        rad, seen = render_linear(scene, rays, tex, rng=rng)
        rad = downsample(rad, SS)
        seen_px = seen[SS // 2::SS, SS // 2::SS]
    else:
        acc = None
        steps = cond.get("motion_steps", 9)
        for k in range(steps):
            s = k / (steps - 1) - 0.5
            wfp = scene.world_from_pattern.copy()
            wfp[:3, 3] += s * np.array(motion)
            sub = Scene(wfp, arm_for(wfp, scene.elbow_up), scene.light, scene.plate)
            r, seen = render_linear(sub, rays, tex, rng=rng)
            acc = r if acc is None else acc + r
        rad = downsample(acc / steps, SS)
        seen_px = seen[SS // 2::SS, SS // 2::SS]
    rgb = camera_effects(rad, cond, rng)
    data, ext = encode(rgb, cond)
    file = f"{name}.{ext}"
    (out_dir / file).write_bytes(data)
    decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    ids, px = visible_corners(scene, board)
    cfb = CAMERA_FROM_WORLD @ WORLD_FROM_BOARD
    cfp = CAMERA_FROM_WORLD @ scene.world_from_pattern
    motion_px = 0.0
    if motion is not None:
        c0 = scene.centres_world()
        a = project(c0 - 0.5 * np.array(motion))
        b = project(c0 + 0.5 * np.array(motion))
        motion_px = float(np.max(np.linalg.norm(a - b, axis=1)))
    return {"file": file, "condition": cond, "camera_from_board": pose_json(cfb), "camera_from_pattern": pose_json(cfp),
            "spheres": sphere_truth(scene, seen_px), "visible_corner_ids": ids, "visible_corners_px": px,
            "motion_blur_px": motion_px, "opencv": opencv_board(decoded, board), "bytes": len(data)}


BASE_COND = {"defocus": 0.55, "vignetting": 0.3, "ae_target": 0.18, "white_balance": [1.0, 1.0, 1.0],
             "format": "jpg", "quality": 85, "subsampling": "420"}
LIGHT = [0.35, 0.25, 1.0]


def at_pixel(u, v, z):
    """The world point at height z seen at pixel (u, v)."""
    und = cv2.undistortPointsIter(np.array([[[u, v]]], float), K, DIST, None, None,
                                  (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 60, 1e-12)).ravel()
    d = WORLD_FROM_CAMERA[:3, :3] @ np.array([und[0], und[1], 1.0])
    eye = WORLD_FROM_CAMERA[:3, 3]
    return list(eye + d * (z - eye[2]) / d[2])


def top_margin(pos, rpy):
    """Distance (pixels) of the highest sphere's outline from the top of the image."""
    wfp = pattern_pose(pos, *rpy)
    top = min(project([c])[0][1] - RADIUS_M * K[1, 1] / np.linalg.norm((CAMERA_FROM_WORLD[:3, :3] @ c)
                                                                        + CAMERA_FROM_WORLD[:3, 3])
              for c in Scene(wfp, [], LIGHT).centres_world())
    return top + 0.5


def near_top(u, z, rpy, margin_px):
    """A pattern position whose highest sphere's outline is `margin_px` below the top of the image."""
    lo, hi = -200.0, 300.0
    for _ in range(60):
        v = 0.5 * (lo + hi)
        if top_margin(at_pixel(u, v, z), rpy) > margin_px:
            hi = v
        else:
            lo = v
    return at_pixel(u, 0.5 * (lo + hi), z)


def fixture_frames():
    """The committed set: one frame per webcam condition, chosen poses."""
    r = math.radians
    f = []

    def add(name, pos, rpy, **cond):
        c = dict(BASE_COND)
        c.update(cond)
        f.append((name, pos, rpy, c))

    plain = (r(35), r(10), r(20))
    add("plain_q85_420", at_pixel(320, 190, 0.15), plain)
    add("warm_dark_q75_pillow", at_pixel(420, 170, 0.12), (r(35), r(-15), r(60)), white_balance=[1.22, 1.0, 0.72],
        ae_target=0.11, quality=75, encoder="pillow")
    add("arm_over_board_q90_422", at_pixel(300, 420, 0.05), (r(30), r(5), r(-10)), quality=90, subsampling="422")
    add("sphere_on_squares_q85_420", at_pixel(250, 285, 0.07), (r(25), r(0), r(35)))
    top = (r(40), r(0), r(10))
    add("near_top_border_q95_444", near_top(330, 0.18, top, 10.0), top, quality=95, subsampling="444")
    add("cut_by_border_q85_420", near_top(330, 0.18, top, -8.0), top)
    add("motion_6px_q85_420", at_pixel(320, 190, 0.15), plain, motion_m=[0.012, 0.0, 0.004])
    add("motion_3px_q85_420", at_pixel(320, 190, 0.15), plain, motion_m=[0.0, 0.0055, 0.0])
    add("vignette_defocus_q92_444_pillow", at_pixel(190, 160, 0.16), (r(30), r(-10), r(-30)), defocus=0.8,
        vignetting=0.8, quality=92, subsampling="444", encoder="pillow")
    add("noisy_q70_420", at_pixel(470, 260, 0.10), (r(25), r(15), r(80)), quality=70, full_well_e=1500.0,
        read_noise_e=10.0, ae_target=0.13)
    return f


def random_frames(n, rng):
    f = []
    for i in range(n):
        pos = at_pixel(rng.uniform(120, 520), rng.uniform(90, 420), rng.uniform(0.05, 0.2))
        rpy = (math.radians(rng.uniform(15, 45)), math.radians(rng.uniform(-20, 20)), math.radians(rng.uniform(-90, 90)))
        c = dict(BASE_COND)
        c["defocus"] = float(rng.uniform(0.4, 0.9))
        c["vignetting"] = float(rng.uniform(0.0, 0.8))
        c["ae_target"] = float(rng.uniform(0.10, 0.26))
        warm = float(rng.uniform(0, 1))
        c["white_balance"] = [1.0 + 0.25 * warm, 1.0, 1.0 - 0.3 * warm]
        c["full_well_e"] = float(rng.uniform(1500, 6000))
        if i % 2 == 0:
            c.update(format="jpg", quality=85, subsampling="420")
        else:
            c.update(format=["png", "jpg", "jpg"][i % 3], quality=int(rng.choice([70, 80, 90, 95])),
                     subsampling=str(rng.choice(["420", "422", "444"])), encoder=str(rng.choice(["opencv", "pillow"])))
        if i % 7 == 3:
            ang = rng.uniform(0, 2 * math.pi)
            c["motion_m"] = [0.012 * math.cos(ang), 0.012 * math.sin(ang), 0.0]
        f.append((f"random_{i:03d}", pos, rpy, c))
    return f


def main():
    mode = sys.argv[1] if len(sys.argv) > 1 else "fixture"
    if mode == "fixture":
        out_dir = pathlib.Path(sys.argv[2]) if len(sys.argv) > 2 else FIXTURE
        frames, seed = fixture_frames(), 12
    else:
        n = int(sys.argv[2]) if len(sys.argv) > 2 else 40
        out_dir = pathlib.Path(sys.argv[3]) if len(sys.argv) > 3 else ROOT / "target/independent-frames"
        seed = int(sys.argv[4]) if len(sys.argv) > 4 else 7
        frames = random_frames(n, np.random.default_rng(seed))
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    board, tex = board_texture()
    rays = pixel_rays(SS)
    records = []
    for name, pos, rpy, cond in frames:
        wfp = pattern_pose(pos, *rpy)
        scene = Scene(wfp, arm_for(wfp), LIGHT)
        scene.elbow_up = 0.18
        rec = render_frame(name, scene, cond, rays, tex, board, rng, out_dir)
        records.append(rec)
        vis = [round(s["visible_px"]) for s in rec["spheres"]]
        print(f"{rec['file']}: {rec['bytes']} B, visible corners {len(rec['visible_corner_ids'])}, opencv "
              f"{len(rec['opencv']['ids'])}, sphere px {vis}, margins "
              f"{[round(s['border_margin_px'], 1) for s in rec['spheres']]}, motion {rec['motion_blur_px']:.1f} px")
    if mode == "fixture":
        # A webcam frame cut short in transfer.
        first = (out_dir / records[0]["file"]).read_bytes()
        (out_dir / "truncated.jpg").write_bytes(first[: len(first) * 2 // 3])
    meta = {"generator": "tools/independent_frames/make_frames.py", "opencv_version": cv2.__version__,
            "image_size": [W, H], "camera": {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2],
                                             "dist": DIST.tolist()},
            "board": {"squares_x": SQUARES[0], "squares_y": SQUARES[1], "square_length_m": SQUARE_M,
                      "marker_length_m": MARKER_M, "dictionary": "DICT_4X4_50"},
            "world_from_board": pose_json(WORLD_FROM_BOARD), "camera_from_world": pose_json(CAMERA_FROM_WORLD),
            "pattern": {"centres_mm": CENTRES_MM.tolist(), "sphere_diameter_mm": 2000 * RADIUS_M},
            "convention": "pixels: centre of the top-left pixel at (0, 0); poses: p_in_a = R p_in_b + t",
            "frames": records}
    (out_dir / "truth.json").write_text(json.dumps(meta, indent=None, separators=(",", ":")) + "\n")


if __name__ == "__main__":
    main()
