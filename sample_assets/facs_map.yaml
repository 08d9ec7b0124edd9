# pikupiku-usd map for Apple ARKit's 52 blendshapes (ARFaceAnchor.BlendShapeLocation names).
#
# Each channel names the FACS action unit whose real motion it should be detailed with. A channel
# draws its patches from every reference curve named after its AU (OpenFace "AU12_r" -> AU12) AND
# from every reference curve named after the channel itself, so with the Live Link Face take below
# every ARKit channel has data by name; the AU decides what OpenFace (or other AU) references add.
# null = listed on purpose and left untouched. Per-channel overrides use the sampler's option names,
# e.g. `mouthSmileLeft: {au: AU12, alpha: 0.85, window: 21, strength: 0.8}`.
#
# The correspondences follow the public ARKit -> FACS tables (browInnerUp AU01, browOuterUp AU02,
# browDown AU04, eyeWide AU05, cheekSquint AU06, eyeSquint AU07, noseSneer AU09, mouthUpperUp AU10,
# mouthSmile AU12, mouthDimple AU14, mouthFrown AU15, mouthShrugLower AU17, mouthStretch AU20,
# mouthPress AU24, jawOpen AU26, mouthRoll AU28, eyeBlink AU45). Entries marked "disputed" say what
# the alternatives are and why this one was chosen. "r = ..." figures are Pearson correlations
# measured over the two MIT Live Link Face takes in the project's reference data (alexdjulin
# alex_rom_3 and JMTechArt MySlate_3), in that order.
# OpenFace 2.x has intensity curves only for AU01 02 04 05 06 07 09 10 12 14 15 17 20 23 25 26 45;
# channels mapped to any other AU get OpenFace data from none of its columns (only by name).
version: 1
defaults:                  # sampler options for every channel
  window: 15
  # alpha 0.7 rather than the sampler's 0.9, as `benchmarks/bench_quality.py --sweep` measures it
  # (lively mode with version 3's level match and coupled twins, this take as reference, over the
  # sample's 32 detailed channels): at 0.9 the synthesized past outweighs the blocking and releases
  # lag (RMS distance to the blocking 0.155 of its range, 0.057 at 0.7), though its held steps are
  # the most like the take's (realism KS 0.20, 0.27 at 0.7); at 0.8 the holds move less than the
  # take does at the same levels (hold jerk 0.70 of the take's, 0.99 at 0.7) and trace less closely
  # (0.071); at 0.6 they move more than the take (1.32). Frozen hold frames stay at 3-9% from 0.6 to
  # 0.9 (the take: 6%). Window 13 traces a little closer (0.047) with steps as like the take's
  # (0.26); 17 traces less closely (0.063).
  alpha: 0.7
references:                # reference files, relative to this YAML
  - reference/llf_alexdjulin_alex_rom_3.csv
channels:                  # blendshape / morph target name -> action unit
  # --- eyes ---
  # eyeBlink: AU45 (blink) rather than AU43 (eyes closed, a held closure): the usual tables use
  # AU45, and OpenFace tracks AU45, not AU43.
  eyeBlinkLeft: AU45
  eyeBlinkRight: AU45
  # Gaze: FACS codes eye movements as AU61-AU64, but they are head/eye-position codes that OpenFace
  # does not output, and sampled twitches of gaze read as tracking noise; left untouched.
  eyeLookDownLeft: null
  eyeLookDownRight: null
  eyeLookInLeft: null
  eyeLookInRight: null
  eyeLookOutLeft: null
  eyeLookOutRight: null
  eyeLookUpLeft: null
  eyeLookUpRight: null
  # eyeSquint (disputed): AU07 (lid tightener) vs AU44 (squint) vs AU06 (cheek
  # raiser, which also narrows the eye). AU07: the common ARKit tables use it, OpenFace tracks it
  # (not AU44), and AU06 is already cheekSquint (the two co-move, r = 0.71 / 0.69, but stay distinct).
  eyeSquintLeft: AU07
  eyeSquintRight: AU07
  eyeWideLeft: AU05
  eyeWideRight: AU05
  # --- jaw ---
  # jawForward: AU29 (jaw thrust). Not in OpenFace, so its data comes from the take by name.
  jawForward: AU29
  # Jaw-side shapes (FACS AU30, jaw sideways) are left untouched: a sampled sideways twitch of the
  # whole jaw reads as a glitch, and OpenFace has no AU30 curve.
  jawLeft: null
  jawRight: null
  # jawOpen: AU26 (jaw drop). AU27 (mouth stretch) is the extreme wide-open variant; AU26 is the
  # usual correspondence and the one OpenFace tracks.
  jawOpen: AU26
  # --- mouth ---
  # mouthClose (disputed): AU24 (lip pressor), AU23 (lip tightener) or AU08 (lips toward each
  # other). Apple defines mouthClose as closure of the lips independent of jaw position, i.e. the
  # lips meeting while the jaw hangs open (it follows jawOpen, r = 0.49 / 0.28, and not mouthPress,
  # r = -0.31 / -0.31): that is FACS AU08, usually scored with AU25+26. AU24 belongs to mouthPress,
  # and AU23 would pull in OpenFace lip-tightening, a different motion. AU08 is not in OpenFace, so
  # the data comes from the take by name.
  mouthClose: AU08
  # mouthFunnel: AU22 (lip funneler); mouthPucker: AU18 (lip pucker). Neither is in OpenFace.
  mouthFunnel: AU22
  mouthPucker: AU18
  # mouthLeft / mouthRight (disputed): FACS has no AU for moving the closed mouth sideways (the
  # nearest are unilateral AU14/AU20, or AU30 through the jaw). Left untouched like the jaw-side
  # shapes; `{au: null}` would instead detail them from the take's own mouthLeft/mouthRight curves.
  mouthLeft: null
  mouthRight: null
  mouthSmileLeft: AU12
  mouthSmileRight: AU12
  mouthFrownLeft: AU15
  mouthFrownRight: AU15
  mouthDimpleLeft: AU14
  mouthDimpleRight: AU14
  mouthStretchLeft: AU20
  mouthStretchRight: AU20
  # mouthRoll: AU28 (lip suck). OpenFace only classifies AU28 (AU28_c, no intensity), so the data
  # comes from the take by name.
  mouthRollLower: AU28
  mouthRollUpper: AU28
  mouthShrugLower: AU17
  # mouthShrugUpper (disputed): AU17 (chin raiser, which pushes both lips up) or AU10 (upper lip
  # raiser). AU10: in both takes mouthShrugUpper moves with mouthUpperUp (r = 0.81 / 0.85) and not
  # with mouthShrugLower (r = 0.03 / -0.54), so it behaves as an upper-lip raise, not a chin raise.
  mouthShrugUpper: AU10
  # mouthPress (disputed): AU24 (lip pressor) vs AU23 (lip tightener). AU24: pressing the lips
  # together is AU24's action; AU23 narrows the lips. AU24 is not in OpenFace (data by name).
  mouthPressLeft: AU24
  mouthPressRight: AU24
  # mouthLowerDown (disputed): AU16 (lower lip depressor) vs AU25 (lips part). AU16 is the FACS
  # action of the shape, but in both takes mouthLowerDownLeft follows jawOpen (r = 0.79 / 0.66): the
  # tracker reports it as the lips parting with the jaw, which is AU25, and OpenFace tracks AU25
  # (not AU16), so AU25 references add matching motion.
  mouthLowerDownLeft: AU25
  mouthLowerDownRight: AU25
  mouthUpperUpLeft: AU10
  mouthUpperUpRight: AU10
  # --- brows, cheeks, nose ---
  browDownLeft: AU04
  browDownRight: AU04
  browInnerUp: AU01
  browOuterUpLeft: AU02
  browOuterUpRight: AU02
  # cheekPuff (disputed only in that it is not a muscle action): AU34 (puff), an air-action code
  # OpenFace does not track; the data comes from the take by name.
  cheekPuff: AU34
  cheekSquintLeft: AU06
  cheekSquintRight: AU06
  noseSneerLeft: AU09
  noseSneerRight: AU09
  # --- tongue ---
  # tongueOut: FACS code 19 (tongue show) is an action descriptor, not a muscle AU, OpenFace has
  # no curve for it, and sampled twitches of the tongue look wrong; left untouched.
  tongueOut: null
unmapped: keep
