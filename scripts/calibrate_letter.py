#!/usr/bin/env python3
"""Calibrates a letter scene's scripted pushes so that its desired image follows the real letter.

An offline aid for scene authors (not part of the build or CI; needs python3, numpy and
OpenCV's Python bindings, e.g. `apt-get install python3-opencv`). It writes lanes of horizontal
pushes (tool 2 cm wide, yaw 0) every SPACING mm across the image, each ending where the real
profile (scenes/letters/real_profiles.toml) is deepest under the tool's face, then repeats:
render the desired image with `sandservo render SCENE --desired`, measure its profile (the
rightmost column of the largest sand blob at rows v = 0, 20, ..., 460, as the tests do) and the
contour roughness (perimeter over the perimeter after a sigma-15 px blur, as the look contract
does), and move each lane's end by 0.8 of the error at its row. A push is chaotic, so the
numbers move by a few px and a few hundredths of roughness between rounds and between seeds:
check the result with other seeds (`--seed`) before adopting it.

Usage: scripts/calibrate_letter.py LETTER ROUNDS [--spacing-mm 6] [--seed S]
                                   [--keep-lanes | --radial] [--state FILE]
  --keep-lanes: keep the rows of the scene's own pushes (the E's slot pushes, placed so that
  the 2 cm tool stays inside the slots) and calibrate only where they end.
  --radial: pushes along the real letter's inward normal instead of horizontal lanes, one
  every SPACING mm of its arclength, the tool turned (`yaw_rad`) so that its 2 cm face leads,
  as a hand shapes a bay (the C: `push_c 4 --radial --spacing-mm 12.22 --seed 3`); each
  lane's end moves along its push by 0.8 of the error at its row over the push's u share.
  LETTER: push_c | push_e | push_sigma
Writes OUT_DIR/LETTER.toml (a copy of scenes/scenes/LETTER.toml with the new actions) and
OUT_DIR/LETTER_desired.png each round (OUT_DIR: --out, default /tmp/calibrate-letter).
"""
import argparse, json, os, re, subprocess, sys, tomllib
import numpy as np
import cv2

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Camera of the letter scenes: 0.40 m up, fx 615 px, the sand's top 24 mm above the floor.
M_PER_PX = 0.000611
U_CENTRE, V_CENTRE = 320, 240
U_INITIAL = 415  # the initial straight contour
TOOL_HALF_X_M = 0.012  # the tip's half length along the push
START_X_M = 0.1  # pushes start outside the bed


def profile_and_roughness(path, rows):
    img = cv2.imread(path)
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    sand = ((hsv[:, :, 1] < 70) & (hsv[:, :, 2] > 110)).astype(np.uint8) * 255
    sand = cv2.morphologyEx(sand, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    _, lab, st, _ = cv2.connectedComponentsWithStats(sand, connectivity=8)
    blob = (lab == 1 + int(np.argmax(st[1:, cv2.CC_STAT_AREA]))).astype(np.uint8) * 255
    prof = np.array([int(np.nonzero(blob[v])[0].max()) if blob[v].any() else 0
                     for v in range(blob.shape[0])])

    def perimeter(mask):
        cs, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        return cv2.arcLength(max(cs, key=cv2.contourArea), True)

    f = cv2.GaussianBlur(blob.astype(np.float32) / 255, (0, 0), 15,
                         borderType=cv2.BORDER_REFLECT_101)
    smooth = (f > 0.5 - 1e-6).astype(np.uint8) * 255
    return prof, perimeter(blob) / perimeter(smooth)


def lane(i, y, target_u, corr):
    """A horizontal push at y ending where the letter is deepest under the tool's face,
    moved by the lane's correction: (index, row, start, end), or None where the letter is
    less than 4 px inside the initial contour."""
    v = V_CENTRE - y / M_PER_PX
    lo, hi = int(max(0, v - 10)), int(min(len(target_u) - 1, v + 10))
    u = float(np.min(target_u[lo:hi + 1]))
    if U_INITIAL - u < 4:
        return None
    x_end = (u - U_CENTRE) * M_PER_PX + TOOL_HALF_X_M - corr.get(str(i), 0.0)
    return (i, v, [START_X_M, y], [x_end, y])


def lanes(target_u, spacing_m, corr):
    """Horizontal pushes every spacing_m along y."""
    y_top = V_CENTRE * M_PER_PX
    n = int(2 * y_top / spacing_m)
    out = [lane(i, y_top - i * spacing_m, target_u, corr) for i in range(n + 1)]
    return [p for p in out if p is not None]


def radial_lanes(target_u, spacing_m, corr):
    """Pushes along the real letter's inward normal (the contour smoothed over sigma 20 px),
    one every spacing_m of its arclength, the tool turned so that its 2 cm face leads, each
    ending with its face on the letter, moved by the lane's correction along the push:
    (index, row, start, end, yaw, the push's share along -u)."""
    v = np.arange(len(target_u), dtype=float)
    u = cv2.GaussianBlur(target_u.reshape(-1, 1).astype(np.float64), (1, 0), 20,
                         borderType=cv2.BORDER_REPLICATE).ravel()
    x, y = (u - U_CENTRE) * M_PER_PX, (V_CENTRE - v) * M_PER_PX
    tx, ty = np.gradient(x), np.gradient(y)
    norm = np.hypot(tx, ty)
    # Inward (towards the sand, -u): the tangent (tx, ty) runs down the image (ty < 0); its
    # right-hand normal (ty, -tx) has x < 0.
    dx, dy = ty / norm, -tx / norm
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    out = []
    for i, s in enumerate(np.arange(0.0, arc[-1] + 1e-9, spacing_m)):
        k = int(np.clip(np.searchsorted(arc, s), 0, len(v) - 1))
        if U_INITIAL - target_u[k] < 4:
            continue
        d = np.array([dx[k], dy[k]])
        end = np.array([x[k], y[k]]) + (corr.get(str(i), 0.0) - TOOL_HALF_X_M) * d
        # Start outside the bed: the centre beyond x = START_X_M along -d.
        length = (START_X_M - end[0]) / max(-d[0], 0.3)
        start = end - length * d
        # The face leads when the tool is turned half a turn from the push's direction.
        yaw = float(np.arctan2(d[1], d[0]) % (2 * np.pi) - np.pi)
        out.append((i, float(v[k]), list(start), list(end), yaw, float(-d[0])))
    return out


def scene_lanes(src, target_u, corr):
    """The scene's own horizontal pushes (their rows kept, their ends calibrated)."""
    ys = [float(y) for y in re.findall(r'from_m = \[[-0-9.]+, ([-0-9.]+)\]', src)]
    out = [lane(i, y, target_u, corr) for i, y in enumerate(ys)]
    return [p for p in out if p is not None]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("letter")
    ap.add_argument("rounds", type=int)
    ap.add_argument("--spacing-mm", type=float, default=6.0)
    ap.add_argument("--seed", type=int)
    ap.add_argument("--keep-lanes", action="store_true",
                    help="calibrate the scene's own pushes (their rows), not a lane grid")
    ap.add_argument("--radial", action="store_true",
                    help="pushes along the letter's inward normal, the tool turned to face them")
    ap.add_argument("--state", help="JSON file of the lane corrections (kept between runs)")
    ap.add_argument("--out", default="/tmp/calibrate-letter")
    ap.add_argument("--bin", default=os.path.join(
        os.environ.get("CARGO_TARGET_DIR", "/var/cache/sandservo/target"), "release/sandservo"))
    a = ap.parse_args()
    with open(os.path.join(ROOT, "scenes/letters/real_profiles.toml"), "rb") as f:
        real = tomllib.load(f)
    rows, real_u = real["rows_px"], real[a.letter]
    target = np.interp(np.arange(480), rows, real_u)
    os.makedirs(a.out, exist_ok=True)
    state = a.state or os.path.join(a.out, f"{a.letter}_state.json")
    corr = json.load(open(state)) if os.path.exists(state) else {}
    src = open(os.path.join(ROOT, f"scenes/scenes/{a.letter}.toml")).read()
    for r in range(a.rounds):
        if a.radial:
            pushes = radial_lanes(target, a.spacing_mm / 1000, corr)
        else:
            pushes = [p + (0.0, 1.0) for p in (scene_lanes(src, target, corr) if a.keep_lanes
                                               else lanes(target, a.spacing_mm / 1000, corr))]
        actions = "\n".join(
            f'  {{ kind = "push", from_m = [{s[0]:.4f}, {s[1]:.4f}], '
            f'to_m = [{e[0]:.4f}, {e[1]:.4f}]' + (f', yaw_rad = {yaw:.4f}' if yaw else '')
            + ' },' for _, _, s, e, yaw, _ in pushes)
        scene = os.path.join(a.out, f"{a.letter}.toml")
        with open(scene, "w") as f:
            f.write(re.sub(r"actions = \[\n.*?\n\]", "actions = [\n" + actions + "\n]", src,
                           flags=re.S))
        png = os.path.join(a.out, f"{a.letter}_desired.png")
        cmd = [a.bin, "render", scene, "--desired", "--out", png]
        if a.seed is not None:
            cmd += ["--seed", str(a.seed)]
        subprocess.run(cmd, check=True, capture_output=True)
        prof, rough = profile_and_roughness(png, rows)
        du = np.mean([abs(prof[v] - u) for v, u in zip(rows, real_u)])
        print(f"round {r}: {len(pushes)} pushes, mean |du| {du:.1f} px, roughness {rough:.3f}",
              flush=True)
        for i, v, _, _, _, along_u in pushes:
            lo, hi = max(0, int(v) - 6), min(480, int(v) + 7)
            err_px = np.mean(prof[lo:hi]) - np.mean(target[lo:hi])  # > 0: not deep enough
            # A move along the push moves the contour along u by its u share.
            step = 0.8 * err_px * M_PER_PX / max(along_u, 0.5)
            corr[str(i)] = float(np.clip(corr.get(str(i), 0.0) + step, -0.03, 0.05))
        json.dump(corr, open(state, "w"))


if __name__ == "__main__":
    sys.exit(main())
