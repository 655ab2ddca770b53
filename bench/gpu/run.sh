#!/usr/bin/env bash
# The GPU timing of issue 16, on the device machine (after bench/gpu/prepare.sh here): a
# paper-spec scene (bench/paper-spec/paper.toml, its fi39 scene: 2500 x 2500, 64 spp, four
# lightings) generated with BALLAST_ACCEL=gpu. Writes under $OUT: the adapter (gpu.csv), the
# logs, the scene's scene.json (render_stats.seconds is the top view's radiance, the figure the
# issue asks for: at most 30 s on one H100) and summary.txt. A tiny dataset first proves the
# adapter and the kernel compile in seconds, so a broken driver setup costs little device time.
# CONFIG, SHARD and SMOKE_ONLY=1 change what runs (SMOKE_ONLY=1 CONFIG=tests/fixtures/tiny.toml
# tries the script on lavapipe here).
set -uo pipefail
cd "$(dirname "$0")/../.."
out=${OUT:-target/gpu-run}
mkdir -p "$out"
carry=target/gpu-carry
bin=$carry/ballast-synth
for f in "$carry"/*.deb; do
  [ -e "$f" ] && dpkg -x "$f" /
done
ldconfig 2>/dev/null || true
icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
[ -f "$icd" ] && export VK_DRIVER_FILES=$icd
(nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv || echo "no nvidia-smi") > "$out/gpu.csv" 2>&1
cat "$out/gpu.csv"
threads=$(nproc)
summary() {
  python3 - "$1" "$2" <<'PY' | tee -a "$OUT_SUMMARY"
import json, sys
label, path = sys.argv[1], sys.argv[2]
d = json.load(open(path))
t, r = d["timings"], d["render"]
s = t["render_stats"]
print(f"{label}: accel {r['accel']}, device {r.get('device')}")
print(f"  radiance (top view) {s['seconds']:.2f} s, {s['rays'] / 1e9:.3f} G rays, "
      f"{s['rays'] / max(s['seconds'], 1e-9) / 1e6:.2f} M rays/s, {s['samples']} samples")
print(f"  render stage {t['render_s']:.1f} s, pile {t['pile_s']:.1f} s, whole scene {t['total_s']:.1f} s")
PY
}
export OUT_SUMMARY=$out/summary.txt
: > "$OUT_SUMMARY"
start=$(date +%s)
rm -rf /tmp/gpu-tiny
if ! BALLAST_ACCEL=gpu "$bin" generate --config tests/fixtures/tiny.toml --out /tmp/gpu-tiny \
    --threads "$threads" > "$out/tiny.log" 2>&1; then
  echo "tiny dataset failed on the GPU:"; tail -30 "$out/tiny.log"; exit 1
fi
echo "tiny dataset: $(( $(date +%s) - start )) s" | tee -a "$OUT_SUMMARY"
summary "tiny s00000-fi7" /tmp/gpu-tiny/scenes/s00000-fi7/scene.json
[ "${SMOKE_ONLY:-0}" = 1 ] && exit 0
rm -rf /tmp/gpu-ps
t1=$(date +%s)
if ! BALLAST_ACCEL=gpu "$bin" generate --config "${CONFIG:-bench/paper-spec/paper.toml}" \
    --shard "${SHARD:-4/5}" --out /tmp/gpu-ps --threads "$threads" > "$out/paper-spec.log" 2>&1; then
  echo "paper-spec scene failed on the GPU:"; tail -30 "$out/paper-spec.log"; exit 1
fi
echo "paper-spec generate: $(( $(date +%s) - t1 )) s wall" | tee -a "$OUT_SUMMARY"
for s in /tmp/gpu-ps/scenes/*/scene.json; do
  cp "$s" "$out/paper-spec-scene.json"
  summary "paper-spec $(basename "$(dirname "$s")")" "$s"
done
