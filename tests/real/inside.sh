#!/usr/bin/env bash
# The real tier's checks that need no window, run where `blender` is a real Blender binary (tests/real/run.sh runs
# this inside ../shared/tools/real-blender's Debian root): Blender's own extension commands on the repository, and
# every `blender -b …` command of the README verbatim, with its exit code and outputs. Writes $OUT/real.log;
# exits non-zero when a check fails.
set -u
OUT=${OUT:-out/real}
mkdir -p "$OUT"
LOG=$OUT/real.log
: >"$LOG"
fail=0
say() { echo "$*" | tee -a "$LOG"; }
check() {  # check NAME EXPECTED_EXIT COMMAND...
  local name=$1 want=$2; shift 2
  local start=$SECONDS
  "$@" >"$OUT/$name.out" 2>&1
  local rc=$?
  if [ "$rc" = "$want" ]; then say "ok   $name (exit $rc, $((SECONDS - start)) s)"
  else say "FAIL $name: exit $rc, expected $want (see $OUT/$name.out)"; tail -n 15 "$OUT/$name.out" | tee -a "$LOG"; fail=1; fi
  if grep -q "Traceback" "$OUT/$name.out"; then say "FAIL $name: a Python traceback"; fail=1; fi
}
expect_file() { if [ -s "$1" ]; then say "ok   $1 written"; else say "FAIL $1 missing"; fail=1; fi; }

say "$(blender --version 2>/dev/null | head -n 1)"
rm -rf /tmp/procage-dist && mkdir -p /tmp/procage-dist
ZIP=/tmp/procage-dist/procage-0.1.0.zip
check ext-build 0 blender -b --command extension build --source-dir . --output-dir /tmp/procage-dist
check ext-validate 0 blender -b --command extension validate "$ZIP"
check ext-install 0 blender -b --command extension install-file -r user_default -e "$ZIP"
# the enabled state: install-file -e enables and saves it; addon_utils.enable(default_set=False) would not persist
check ext-enabled 0 blender -b --python-exit-code 1 --python-expr \
  "import addon_utils, sys; s = addon_utils.check('bl_ext.user_default.procage'); print('enabled:', s); sys.exit(0 if s[1] else 1)"

# the README's blender -b commands, verbatim, in order (a CityJSON city.json with a building "ID" beside them)
python3 - <<'PY'
import json
verts, objects = [], {}
for name, x0 in (("ID", 0), ("neighbour", 6)):
    base = len(verts)
    verts += [[x0 + x, y, z] for z in (0, 4) for (x, y) in ((0, 0), (4, 0), (4, 4), (0, 4))]
    faces = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    objects[name] = {"type": "Building", "geometry": [
        {"type": "Solid", "lod": "1", "boundaries": [[[[base + i for i in f]] for f in faces]]}]}
json.dump({"type": "CityJSON", "version": "2.0", "CityObjects": objects, "vertices": verts}, open("city.json", "w"))
PY
python3 - "$OUT/readme_commands.txt" <<'PY'
import re, sys
text = open("README.md", encoding="utf-8").read()
cmds = []
for block in re.findall(r"```sh\n(.*?)```", text, re.S):
    for cmd in block.replace("\\\n", " ").splitlines():
        cmd = " ".join(cmd.split())
        if cmd.startswith("blender -b"):
            cmds.append(cmd)
open(sys.argv[1], "w").write("\n".join(cmds) + "\n")
PY
has_usd=$(blender -b --python-expr "import bpy
try:
    bpy.ops.wm.usd_export.get_rna_type(); print('USD yes')
except KeyError:
    print('USD no')" 2>/dev/null | grep -o 'USD [a-z]*')
say "exporters: $has_usd"
i=0
while IFS= read -r cmd; do
  i=$((i + 1))
  want=0
  case "$cmd" in *".usdc"*) [ "$has_usd" = "USD no" ] && want=2 ;; esac
  say "readme[$i]: $cmd"
  check "readme-$i" "$want" bash -c "$cmd"
  case "$cmd" in *".usdc"*) [ "$want" = 2 ] && { grep -q "no USD exporter" "$OUT/readme-$i.out" && say "ok   says it has no USD exporter" || { say "FAIL no clear message"; fail=1; }; } ;; esac
done <"$OUT/readme_commands.txt"
expect_file scene.blend
expect_file out/frames/frame_0060.png
expect_file out/aged.glb
[ "$has_usd" = "USD yes" ] && expect_file out/aged.usdc
expect_file out/seq/general_degradation_0060.ply
expect_file out/city/frame_0060.png
cp -r out/frames/frame_0001.png out/frames/frame_0060.png "$OUT/" 2>/dev/null

# Bake to Native: the saved file plays back and renders in a Blender without the extension (a fresh profile,
# factory settings: nothing of ProcAge is loaded), frame 3 differing from frame 1
check native-bake 0 blender -b --factory-startup -P procage_addon/batch.py -- --frames 1-3 --cell-size 0.3 \
  --bake-native --save /tmp/native.blend
check native-playback 0 env BLENDER_USER_RESOURCES=/tmp/procage-no-extension blender -b --factory-startup \
  /tmp/native.blend --python-exit-code 1 --python-expr "
import bpy, sys
assert not [m for m in sys.modules if 'procage' in m], 'ProcAge is loaded'
scene = bpy.context.scene
out = next(o for o in bpy.data.objects if o.get('procage_native_frames') is not None)
seen = []
for f in (1, 3):
    scene.frame_set(f)
    me = out.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    seen.append((len(me.vertices), len(me.polygons), round(sum(v.co.z for v in me.vertices), 3)))
print('native frames 1 and 3 (points, faces, sum z):', seen)
assert seen[0][1] > 0 and seen[0] != seen[1], seen
scene.render.engine = 'CYCLES'
scene.cycles.samples = 4
scene.cycles.use_denoising = False
scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 160, 120, 100
" -o "$OUT/native_####" -f 3
grep -h "native frames" "$OUT/native-playback.out" | tee -a "$LOG"
expect_file "$OUT/native_0003.png"
say "$( [ $fail = 0 ] && echo 'real tier (headless): all checks passed' || echo 'real tier (headless): FAILED')"
exit $fail
