#!/usr/bin/env bash
# `make test-real`: the tier that needs a real Blender binary (not part of `make test`).
#
# 1. tests/real/inside.sh where `blender` is real: Blender's `--command extension build/validate/install-file` on the
#    repository and the README's `blender -b … -P procage_addon/batch.py -- …` commands verbatim, exit codes and
#    outputs checked.
# 2. The UI (with ../shared/tools/real-blender, or REAL_BLENDER=path): the extension installed in a real Blender
#    window under a virtual screen, a building with a viewport weak point, its grid and a bake, the ProcAge sidebar
#    tab open, at frames 1, 30 and 60, the panels and the layer view, the native bake (Bake to Native, then the
#    Display panel and the native object), the panels in German, weak points placed by clicks on the wall and a damage
#    mask painted in Weight Paint; each
#    screenshot's log must hold no Python error. IMAGES=1 copies the screenshots into docs/images/.
#
# PART=headless or PART=ui runs one half. Without a real Blender it says so and exits 0 (CI runs it only where
# the root is present).
set -u
PART=${PART:-all}
cd "$(dirname "$0")/../.."
RB=${REAL_BLENDER:-../shared/tools/real-blender}
fail=0
if [ -x "$RB" ] && [ -f "$("$RB" where 2>/dev/null)/.real-blender-ready" ]; then
  [ "$PART" = ui ] || "$RB" sh 'OUT=/out/real bash tests/real/inside.sh' || fail=1
  OUT=out/real-blender
  [ "$PART" = headless ] && exit $fail
elif command -v blender >/dev/null; then
  OUT=out/real bash tests/real/inside.sh || fail=1
  echo "test-real: no real-blender root: the UI screenshots are skipped"
  exit $fail
else
  echo "test-real: no real Blender here (neither $RB set up nor blender on PATH): skipped"
  exit 0
fi

INSTALL='mkdir -p /tmp/dist && blender -b --command extension build --source-dir /project --output-dir /tmp/dist \
  && blender -b --command extension install-file -r user_default -e /tmp/dist/procage-0.1.0.zip'
TAB="1308 256"        # the sidebar's ProcAge tab (1600x1000 screen)
TAB_DE="1308 340"     # the same tab with the interface in German (the tabs above it have longer names)
BUILDING="1083 96"    # the Building panel's header: collapsing it shows the panels below
GRID="1083 124"       # then the Grid panel's header
SIMULATION="1083 181" # then, with Grid collapsed, the Simulation panel's header: Aging and Display show
SHOTS=${SHOTS:-ui_001 ui_030 ui_060 ui_panels ui_layer ui_bake ui_bake_esc ui_native ui_german ui_place ui_paint}
WALL1="640 760"       # two points on the house's front wall (the view of ui_scene.py's frame_view)
WALL2="560 640"
shot() {  # shot NAME FRAME EXPANDED MODE MODAL CLICKS... (KEY:name presses a key)
  local name=$1 frame=$2 expanded=$3 mode=$4 modal=$5; shift 5
  case " $SHOTS " in *" $name "*) ;; *) return ;; esac
  local wrapper=/tmp/procage-shot-$name.py clicks=()
  printf 'import sys\nsys.argv += ["--", "%s", "%s", "%s", "%s"]\nexec(compile(open("/project/tests/real/ui_scene.py").read(), "ui_scene.py", "exec"))\n' \
    "$frame" "$expanded" "$mode" "$modal" >"$wrapper"
  for xy in "$@"; do
    case "$xy" in KEY:*) clicks+=(--key "${xy#KEY:}") ;; *) clicks+=(--click ${xy% *} ${xy#* }) ;; esac
  done
  # a last harmless key press gives the software-rendered panels two more seconds to settle after the clicks
  "$RB" shot "$wrapper" "$name" --before "$INSTALL" --ready "PROCAGE DRAWN" "${clicks[@]}" --key shift >/dev/null
  local log=$OUT/$name.log
  if [ ! -s "$OUT/$name.png" ] || ! grep -q "PROCAGE READY" "$log"; then echo "FAIL $name: no screenshot or not ready"; fail=1
  elif grep -q "Traceback\|PROCAGE FAILED" "$log"; then echo "FAIL $name: Python error in the log:"; grep -A8 Traceback "$log" | head -n 30; fail=1
  else echo "ok   $name: $OUT/$name.png, no Python error"; fi
}
shot ui_001 1 - AGED 0 "$TAB"
shot ui_030 30 - AGED 0 "$TAB"
shot ui_060 60 - AGED 0 "$TAB"
shot ui_panels 30 ruin_shield AGED 0 "$TAB" "$BUILDING"
shot ui_layer 30 - LAYER 0 "$TAB" "$BUILDING" "$GRID" "$SIMULATION"
# the modal bake as the Bake button starts it: its progress in the Cache panel, then ESC keeps the frames done
MODAL=1500
shot ui_bake 1 - AGED $MODAL "$TAB" "$BUILDING" "$GRID" KEY:Page_Down  # the sidebar scrolled to Cache
shot ui_bake_esc 1 - AGED $MODAL "$TAB" "$BUILDING" "$GRID" KEY:Escape
if case " $SHOTS " in *" ui_bake_esc "*) true ;; *) false ;; esac; then
  log=$OUT/ui_bake_esc.log
  ended=$(grep -o "PROCAGE bake ended: .*" "$log" | head -n 1)
  last=$(echo "$ended" | grep -o "[0-9]\+ cached\|–[0-9]\+" | grep -o "[0-9]\+" | tail -n 1)
  if grep -q "PROCAGE baking frame" "$log" && [ -n "$last" ] && [ "$last" -gt 0 ] && [ "$last" -lt $MODAL ]; then
    echo "ok   modal bake: progress shown, ESC stopped it and kept frames 1–$last ($ended)"
  else
    echo "FAIL modal bake: no progress or ESC did not stop it (${ended:-no end in $log})"; fail=1
  fi
fi
# Bake to Native from its operator: the Display panel shows it, the viewport the native object
shot ui_native 30 - AGED+NATIVE 0 "$TAB" "$BUILDING" "$GRID" "$SIMULATION"
expect_log() {  # expect_log NAME TEXT WHAT
  case " $SHOTS " in *" $1 "*) ;; *) return ;; esac
  if grep -q "$2" "$OUT/$1.log"; then echo "ok   $3"; else echo "FAIL $3: no \"$2\" in $OUT/$1.log"; fail=1; fi
}
expect_log ui_native "PROCAGE native: .* frames (1, 30)" "native bake of frames 1–30"
# the interface in German: the panels' labels from procage_addon/translations.py
shot ui_german 30 - AGED+de_DE 0 "$TAB_DE" "$BUILDING"
expect_log ui_german "PROCAGE language de_DE: Gebäude" "German labels registered"
# Place Weak Points: a click on the sidebar's tab goes to the tab, two clicks on the wall add two weak points to the
# one placed at the cursor; Esc ends the tool
shot ui_place 30 - AGED+PLACE 0 "$TAB" "$WALL1" "$WALL2" KEY:Escape "$BUILDING"
expect_log ui_place "PROCAGE weak points: 3" "two weak points placed by clicks on the wall"
# Paint Damage: Weight Paint on the grid object, a patch painted, the button now Store Painted Damage
shot ui_paint 30 - AGED+PAINT 0 "$TAB" "$BUILDING"
expect_log ui_paint "PROCAGE painted [1-9][0-9]* points; mode PAINT_WEIGHT" "Paint Damage in Weight Paint"
if [ "${IMAGES:-0}" = 1 ] && [ $fail = 0 ]; then
  cp "$OUT"/ui_001.png "$OUT"/ui_030.png "$OUT"/ui_060.png "$OUT"/ui_panels.png "$OUT"/ui_layer.png \
    "$OUT"/ui_bake.png "$OUT"/ui_native.png "$OUT"/ui_german.png "$OUT"/ui_place.png "$OUT"/ui_paint.png docs/images/
  echo "copied the screenshots into docs/images/"
fi
[ $fail = 0 ] && echo "test-real: all passed" || echo "test-real: FAILED"
exit $fail
