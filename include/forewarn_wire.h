/*
 * forewarn wire types for C and C++ peers (iceoryx2 C/C++ bindings).
 *
 * These structs match the Rust `#[repr(C)]` payloads of forewarn's crates/sidecar/src/wire.rs byte for byte
 * (sizes and offsets are checked by tests/it/c_header.rs). Open the iceoryx2 publish-subscribe
 * service with the type name given below (FOREWARN_TYPE_NAME_*), e.g. in C++:
 *
 *   struct forewarn_PoseFrame { ... static constexpr const char* IOX2_TYPE_NAME = "forewarn::PoseFrame.v1"; };
 *
 * Services (default names; each is also an event service of the same name for wake-ups):
 *   forewarn/pose        PoseFrame    -> sidecar   (no overflow: the publisher waits when full)
 *   forewarn/robot       RobotState   -> sidecar
 *   forewarn/hazard      HazardFlags  <- sidecar   (one per pose frame + heartbeats)
 *   forewarn/prediction  Prediction   <- sidecar
 *
 * Units: metres, radians, seconds; stamps are CLOCK_MONOTONIC nanoseconds. Cell frame, z up.
 *
 * A robot control loop must treat a missing HazardFlags heartbeat (none received within its own
 * watchdog) as STOP, and any unknown `level` value as STOP.
 *
 * The second part has the body-tracker keypoint layouts (forewarn_LAYOUTS: COCO-17, BODY_25,
 * MediaPipe 33, Azure Kinect 32, ZED BODY_34/38) and forewarn_map_keypoints(), which maps a
 * tracker's keypoints to the ten joints of a PoseFrame as the Rust adapter does.
 */
#ifndef FOREWARN_WIRE_H
#define FOREWARN_WIRE_H

#include <math.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define FOREWARN_NUM_JOINTS 10
#define FOREWARN_NUM_BONES 9
#define FOREWARN_MAX_ROBOT_JOINTS 8
#define FOREWARN_MAX_PLAN_STEPS 128
#define FOREWARN_MAX_HORIZON 128
#define FOREWARN_ALL_JOINTS_VALID ((1u << FOREWARN_NUM_JOINTS) - 1u)

#define FOREWARN_TYPE_NAME_POSE_FRAME "forewarn::PoseFrame.v1"
#define FOREWARN_TYPE_NAME_ROBOT_STATE "forewarn::RobotState.v1"
#define FOREWARN_TYPE_NAME_HAZARD_FLAGS "forewarn::HazardFlags.v1"
#define FOREWARN_TYPE_NAME_PREDICTION "forewarn::Prediction.v1"

/* Joint order: hip, spine, neck, head, l_shoulder, l_elbow, l_hand, r_shoulder, r_elbow, r_hand. */

/* One tracked person's pose at one instant. 144 bytes, align 8. */
typedef struct forewarn_PoseFrame {
    uint64_t seq;       /* +1 per frame of this person */
    uint64_t stamp_ns;  /* capture time, CLOCK_MONOTONIC ns */
    uint32_t person;    /* person id, stable while tracked */
    uint32_t valid;     /* bit j = joint j tracked */
    float joints[FOREWARN_NUM_JOINTS][3]; /* m, cell frame */
} forewarn_PoseFrame;

/* RobotState.status bits */
#define FOREWARN_ROBOT_STOPPED (1u << 0)
#define FOREWARN_ROBOT_REDUCED_SPEED (1u << 1)

/* The robot's current state and planned motion. 4208 bytes, align 8. */
typedef struct forewarn_RobotState {
    uint64_t seq;
    uint64_t stamp_ns;      /* time of q/qd */
    uint64_t plan_start_ns; /* time of plan waypoint 0 */
    uint64_t plan_dt_ns;    /* time between plan waypoints */
    uint32_t n_joints;      /* <= FOREWARN_MAX_ROBOT_JOINTS */
    uint32_t n_plan;        /* <= FOREWARN_MAX_PLAN_STEPS */
    uint32_t robot;
    uint32_t status;        /* FOREWARN_ROBOT_* bits */
    float q[FOREWARN_MAX_ROBOT_JOINTS];
    float qd[FOREWARN_MAX_ROBOT_JOINTS];
    float plan[FOREWARN_MAX_PLAN_STEPS][FOREWARN_MAX_ROBOT_JOINTS];
} forewarn_RobotState;

/* HazardFlags.level: a larger value is more restrictive; unknown values mean STOP. */
#define FOREWARN_LEVEL_CLEAR 0u
#define FOREWARN_LEVEL_SLOW 1u
#define FOREWARN_LEVEL_STOP 2u

/* HazardFlags.reasons bits */
#define FOREWARN_REASON_PREDICTED_CONTACT (1u << 0)
#define FOREWARN_REASON_SEPARATION_BELOW_PROTECTIVE (1u << 1)
#define FOREWARN_REASON_POSE_STALE (1u << 2)
#define FOREWARN_REASON_POSE_INVALID (1u << 3)
#define FOREWARN_REASON_ROBOT_STATE_STALE (1u << 4)
#define FOREWARN_REASON_ROBOT_STATE_INVALID (1u << 5)
#define FOREWARN_REASON_PHASE_MATCH_POOR (1u << 6)
#define FOREWARN_REASON_INTERNAL_OVERRUN (1u << 7)
#define FOREWARN_REASON_SEQUENCE_ANOMALY (1u << 8)
#define FOREWARN_REASON_TIMING_ANOMALY (1u << 9)
#define FOREWARN_REASON_IMPLAUSIBLE_MOTION (1u << 10)
#define FOREWARN_REASON_CONSERVATIVE_FORECAST (1u << 11)
#define FOREWARN_REASON_WARMING_UP (1u << 12)
#define FOREWARN_REASON_MARGIN_SMALL (1u << 13)
#define FOREWARN_REASON_GEOMETRY_FAILURE (1u << 14)
#define FOREWARN_REASON_PERSON_CAPACITY (1u << 15)
#define FOREWARN_REASON_HEARTBEAT (1u << 16)
#define FOREWARN_REASON_HYSTERESIS_HOLD (1u << 17)
#define FOREWARN_REASON_PREDICTED_SEPARATION (1u << 18)
#define FOREWARN_REASON_ANTICIPATED (1u << 19)
#define FOREWARN_REASON_RESUMED_COLD (1u << 20)

/* HazardFlags.person of a heartbeat sent while nobody is tracked. */
#define FOREWARN_NO_PERSON 0xFFFFFFFFu

/* The sidecar's answer to one pose frame (or a heartbeat). 112 bytes, align 8. */
typedef struct forewarn_HazardFlags {
    uint64_t seq;            /* sidecar's own sequence number */
    uint64_t pose_seq;       /* seq of the pose frame answered */
    uint64_t pose_stamp_ns;  /* stamp of the pose frame answered */
    uint64_t publish_ns;     /* publish time */
    uint64_t compute_ns;     /* sidecar compute time for this frame */
    uint64_t robot_seq;      /* seq of the robot state used (0 = none) */
    uint32_t person;
    uint32_t level;          /* FOREWARN_LEVEL_* */
    uint32_t reasons;        /* FOREWARN_REASON_* bits */
    uint32_t joints;         /* bit j = joint j involved */
    uint32_t limbs;          /* bit b = bone b involved */
    uint32_t links;          /* bit i = robot link i involved */
    uint32_t phase_index;
    uint32_t model_index;
    float min_separation_m;
    float protective_distance_m;
    float time_to_contact_s; /* +inf = none within the horizon */
    float speed_scale;       /* 0 (stop) .. 1 (full speed) */
    float match_cost;
    float phase;
    uint32_t _reserved[2];
} forewarn_HazardFlags;

/* Predicted positions and radii per step, for viewers. 20688 bytes, align 8. */
typedef struct forewarn_Prediction {
    uint64_t seq;
    uint64_t pose_seq;
    uint64_t pose_stamp_ns;  /* step i is at pose_stamp_ns + (i+1)*step_dt_ns */
    uint64_t step_dt_ns;
    uint32_t person;
    uint32_t n_steps;        /* <= FOREWARN_MAX_HORIZON */
    uint32_t level;
    uint32_t _pad;
    float current[FOREWARN_NUM_JOINTS][3];
    float current_radius[FOREWARN_NUM_JOINTS];
    float positions[FOREWARN_MAX_HORIZON][FOREWARN_NUM_JOINTS][3];
    float radii[FOREWARN_MAX_HORIZON][FOREWARN_NUM_JOINTS];
} forewarn_Prediction;

/* ---- Body-tracker keypoint layouts (the tools crate's `tracker` module; docs/trackers.md) ----
 *
 * One person's keypoints of one frame (x, y, z in metres in the cell frame, and a confidence
 * each), in a layout's published order, map to the ten joints above and PoseFrame.valid:
 *   FOREWARN_SOURCE_ONE         the joint is keypoint a;
 *   FOREWARN_SOURCE_MID         the joint is the midpoint of keypoints a and b;
 *   FOREWARN_SOURCE_SPINE_RULE  hip + FOREWARN_SPINE_FRACTION * (neck - hip) of the mapped hip
 *                               and neck (layouts without a spine keypoint).
 * Layouts without a neck keypoint take the midpoint of the shoulders, without a head keypoint
 * the midpoint of the ears; the hands are the wrists. A keypoint is observed when its confidence
 * is >= the threshold (default FOREWARN_DEFAULT_MIN_CONFIDENCE); a joint is valid when every
 * keypoint of its entry is observed (the spine rule's: when the mapped hip and neck are valid),
 * otherwise exactly its valid bit is cleared: no joint is ever taken from another keypoint.
 * forewarn_map_keypoints() below does this; tests/it/c_header.rs checks these tables and that
 * function against the Rust module.
 */
#define FOREWARN_SPINE_FRACTION 0.5
#define FOREWARN_DEFAULT_MIN_CONFIDENCE 0.5
#define FOREWARN_MAX_KEYPOINTS 38
#define FOREWARN_NUM_LAYOUTS 6

/* Indices into forewarn_LAYOUTS. */
#define FOREWARN_LAYOUT_COCO17 0      /* COCO-17 */
#define FOREWARN_LAYOUT_BODY25 1      /* OpenPose BODY_25 (without its 26th entry, Background) */
#define FOREWARN_LAYOUT_MEDIAPIPE33 2 /* MediaPipe Pose, 33 landmarks */
#define FOREWARN_LAYOUT_KINECT32 3    /* Azure Kinect body tracking (K4ABT_JOINT_... without the prefix) */
#define FOREWARN_LAYOUT_ZED34 4       /* ZED SDK BODY_34 */
#define FOREWARN_LAYOUT_ZED38 5       /* ZED SDK BODY_38 */

#define FOREWARN_SOURCE_ONE 0u
#define FOREWARN_SOURCE_MID 1u
#define FOREWARN_SOURCE_SPINE_RULE 2u

/* How one joint is built: kind FOREWARN_SOURCE_*, keypoint indices a and b. */
typedef struct forewarn_JointSource {
    uint8_t kind;
    uint8_t a;
    uint8_t b;
} forewarn_JointSource;

typedef struct forewarn_Layout {
    const char *cli_name;          /* `forewarn convert --keypoints` name */
    const char *name;              /* name in messages */
    uint32_t n_keypoints;
    const char *const *keypoints;  /* published names, published order */
    forewarn_JointSource sources[FOREWARN_NUM_JOINTS];
} forewarn_Layout;

static const char *const forewarn_COCO17_NAMES[17] = {
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee",
    "right_knee", "left_ankle", "right_ankle",
};
static const char *const forewarn_BODY25_NAMES[25] = {
    "Nose", "Neck", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist", "MidHip",
    "RHip", "RKnee", "RAnkle", "LHip", "LKnee", "LAnkle", "REye", "LEye", "REar", "LEar", "LBigToe",
    "LSmallToe", "LHeel", "RBigToe", "RSmallToe", "RHeel",
};
static const char *const forewarn_MEDIAPIPE33_NAMES[33] = {
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
    "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_pinky",
    "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb", "left_hip",
    "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel", "right_heel",
    "left_foot_index", "right_foot_index",
};
static const char *const forewarn_KINECT32_NAMES[32] = {
    "PELVIS", "SPINE_NAVEL", "SPINE_CHEST", "NECK", "CLAVICLE_LEFT", "SHOULDER_LEFT", "ELBOW_LEFT",
    "WRIST_LEFT", "HAND_LEFT", "HANDTIP_LEFT", "THUMB_LEFT", "CLAVICLE_RIGHT", "SHOULDER_RIGHT",
    "ELBOW_RIGHT", "WRIST_RIGHT", "HAND_RIGHT", "HANDTIP_RIGHT", "THUMB_RIGHT", "HIP_LEFT",
    "KNEE_LEFT", "ANKLE_LEFT", "FOOT_LEFT", "HIP_RIGHT", "KNEE_RIGHT", "ANKLE_RIGHT", "FOOT_RIGHT",
    "HEAD", "NOSE", "EYE_LEFT", "EAR_LEFT", "EYE_RIGHT", "EAR_RIGHT",
};
static const char *const forewarn_ZED34_NAMES[34] = {
    "PELVIS", "NAVAL_SPINE", "CHEST_SPINE", "NECK", "LEFT_CLAVICLE", "LEFT_SHOULDER", "LEFT_ELBOW",
    "LEFT_WRIST", "LEFT_HAND", "LEFT_HANDTIP", "LEFT_THUMB", "RIGHT_CLAVICLE", "RIGHT_SHOULDER",
    "RIGHT_ELBOW", "RIGHT_WRIST", "RIGHT_HAND", "RIGHT_HANDTIP", "RIGHT_THUMB", "LEFT_HIP",
    "LEFT_KNEE", "LEFT_ANKLE", "LEFT_FOOT", "RIGHT_HIP", "RIGHT_KNEE", "RIGHT_ANKLE", "RIGHT_FOOT",
    "HEAD", "NOSE", "LEFT_EYE", "LEFT_EAR", "RIGHT_EYE", "RIGHT_EAR", "LEFT_HEEL", "RIGHT_HEEL",
};
static const char *const forewarn_ZED38_NAMES[38] = {
    "PELVIS", "SPINE_1", "SPINE_2", "SPINE_3", "NECK", "NOSE", "LEFT_EYE", "RIGHT_EYE", "LEFT_EAR",
    "RIGHT_EAR", "LEFT_CLAVICLE", "RIGHT_CLAVICLE", "LEFT_SHOULDER", "RIGHT_SHOULDER", "LEFT_ELBOW",
    "RIGHT_ELBOW", "LEFT_WRIST", "RIGHT_WRIST", "LEFT_HIP", "RIGHT_HIP", "LEFT_KNEE", "RIGHT_KNEE",
    "LEFT_ANKLE", "RIGHT_ANKLE", "LEFT_BIG_TOE", "RIGHT_BIG_TOE", "LEFT_SMALL_TOE",
    "RIGHT_SMALL_TOE", "LEFT_HEEL", "RIGHT_HEEL", "LEFT_HAND_THUMB_4", "RIGHT_HAND_THUMB_4",
    "LEFT_HAND_INDEX_1", "RIGHT_HAND_INDEX_1", "LEFT_HAND_MIDDLE_4", "RIGHT_HAND_MIDDLE_4",
    "LEFT_HAND_PINKY_1", "RIGHT_HAND_PINKY_1",
};

static const forewarn_Layout forewarn_LAYOUTS[FOREWARN_NUM_LAYOUTS] = {
    {"coco17", "COCO-17", 17, forewarn_COCO17_NAMES,
     {{FOREWARN_SOURCE_MID, 11, 12},            /* hip: mid(left_hip, right_hip) */
      {FOREWARN_SOURCE_SPINE_RULE, 0, 0},       /* spine: spine rule */
      {FOREWARN_SOURCE_MID, 5, 6},              /* neck: mid(left_shoulder, right_shoulder) */
      {FOREWARN_SOURCE_MID, 3, 4},              /* head: mid(left_ear, right_ear) */
      {FOREWARN_SOURCE_ONE, 5, 0},              /* l_shoulder: left_shoulder */
      {FOREWARN_SOURCE_ONE, 7, 0},              /* l_elbow: left_elbow */
      {FOREWARN_SOURCE_ONE, 9, 0},              /* l_hand: left_wrist */
      {FOREWARN_SOURCE_ONE, 6, 0},              /* r_shoulder: right_shoulder */
      {FOREWARN_SOURCE_ONE, 8, 0},              /* r_elbow: right_elbow */
      {FOREWARN_SOURCE_ONE, 10, 0}}},           /* r_hand: right_wrist */
    {"body25", "OpenPose BODY_25", 25, forewarn_BODY25_NAMES,
     {{FOREWARN_SOURCE_ONE, 8, 0},              /* hip: MidHip */
      {FOREWARN_SOURCE_SPINE_RULE, 0, 0},       /* spine: spine rule */
      {FOREWARN_SOURCE_ONE, 1, 0},              /* neck: Neck */
      {FOREWARN_SOURCE_MID, 18, 17},            /* head: mid(LEar, REar) */
      {FOREWARN_SOURCE_ONE, 5, 0},              /* l_shoulder: LShoulder */
      {FOREWARN_SOURCE_ONE, 6, 0},              /* l_elbow: LElbow */
      {FOREWARN_SOURCE_ONE, 7, 0},              /* l_hand: LWrist */
      {FOREWARN_SOURCE_ONE, 2, 0},              /* r_shoulder: RShoulder */
      {FOREWARN_SOURCE_ONE, 3, 0},              /* r_elbow: RElbow */
      {FOREWARN_SOURCE_ONE, 4, 0}}},            /* r_hand: RWrist */
    {"mediapipe33", "MediaPipe Pose 33", 33, forewarn_MEDIAPIPE33_NAMES,
     {{FOREWARN_SOURCE_MID, 23, 24},            /* hip: mid(left_hip, right_hip) */
      {FOREWARN_SOURCE_SPINE_RULE, 0, 0},       /* spine: spine rule */
      {FOREWARN_SOURCE_MID, 11, 12},            /* neck: mid(left_shoulder, right_shoulder) */
      {FOREWARN_SOURCE_MID, 7, 8},              /* head: mid(left_ear, right_ear) */
      {FOREWARN_SOURCE_ONE, 11, 0},             /* l_shoulder: left_shoulder */
      {FOREWARN_SOURCE_ONE, 13, 0},             /* l_elbow: left_elbow */
      {FOREWARN_SOURCE_ONE, 15, 0},             /* l_hand: left_wrist */
      {FOREWARN_SOURCE_ONE, 12, 0},             /* r_shoulder: right_shoulder */
      {FOREWARN_SOURCE_ONE, 14, 0},             /* r_elbow: right_elbow */
      {FOREWARN_SOURCE_ONE, 16, 0}}},           /* r_hand: right_wrist */
    {"kinect32", "Azure Kinect 32", 32, forewarn_KINECT32_NAMES,
     {{FOREWARN_SOURCE_ONE, 0, 0},              /* hip: PELVIS */
      {FOREWARN_SOURCE_ONE, 1, 0},              /* spine: SPINE_NAVEL */
      {FOREWARN_SOURCE_ONE, 3, 0},              /* neck: NECK */
      {FOREWARN_SOURCE_ONE, 26, 0},             /* head: HEAD */
      {FOREWARN_SOURCE_ONE, 5, 0},              /* l_shoulder: SHOULDER_LEFT */
      {FOREWARN_SOURCE_ONE, 6, 0},              /* l_elbow: ELBOW_LEFT */
      {FOREWARN_SOURCE_ONE, 7, 0},              /* l_hand: WRIST_LEFT */
      {FOREWARN_SOURCE_ONE, 12, 0},             /* r_shoulder: SHOULDER_RIGHT */
      {FOREWARN_SOURCE_ONE, 13, 0},             /* r_elbow: ELBOW_RIGHT */
      {FOREWARN_SOURCE_ONE, 14, 0}}},           /* r_hand: WRIST_RIGHT */
    {"zed34", "ZED BODY_34", 34, forewarn_ZED34_NAMES,
     {{FOREWARN_SOURCE_ONE, 0, 0},              /* hip: PELVIS */
      {FOREWARN_SOURCE_ONE, 1, 0},              /* spine: NAVAL_SPINE */
      {FOREWARN_SOURCE_ONE, 3, 0},              /* neck: NECK */
      {FOREWARN_SOURCE_ONE, 26, 0},             /* head: HEAD */
      {FOREWARN_SOURCE_ONE, 5, 0},              /* l_shoulder: LEFT_SHOULDER */
      {FOREWARN_SOURCE_ONE, 6, 0},              /* l_elbow: LEFT_ELBOW */
      {FOREWARN_SOURCE_ONE, 7, 0},              /* l_hand: LEFT_WRIST */
      {FOREWARN_SOURCE_ONE, 12, 0},             /* r_shoulder: RIGHT_SHOULDER */
      {FOREWARN_SOURCE_ONE, 13, 0},             /* r_elbow: RIGHT_ELBOW */
      {FOREWARN_SOURCE_ONE, 14, 0}}},           /* r_hand: RIGHT_WRIST */
    {"zed38", "ZED BODY_38", 38, forewarn_ZED38_NAMES,
     {{FOREWARN_SOURCE_ONE, 0, 0},              /* hip: PELVIS */
      {FOREWARN_SOURCE_ONE, 2, 0},              /* spine: SPINE_2 */
      {FOREWARN_SOURCE_ONE, 4, 0},              /* neck: NECK */
      {FOREWARN_SOURCE_MID, 8, 9},              /* head: mid(LEFT_EAR, RIGHT_EAR) */
      {FOREWARN_SOURCE_ONE, 12, 0},             /* l_shoulder: LEFT_SHOULDER */
      {FOREWARN_SOURCE_ONE, 14, 0},             /* l_elbow: LEFT_ELBOW */
      {FOREWARN_SOURCE_ONE, 16, 0},             /* l_hand: LEFT_WRIST */
      {FOREWARN_SOURCE_ONE, 13, 0},             /* r_shoulder: RIGHT_SHOULDER */
      {FOREWARN_SOURCE_ONE, 15, 0},             /* r_elbow: RIGHT_ELBOW */
      {FOREWARN_SOURCE_ONE, 17, 0}}},           /* r_hand: RIGHT_WRIST */
};

/* forewarn_map_keypoints() results */
#define FOREWARN_TRACKER_OK 0
#define FOREWARN_TRACKER_COUNT (-1)      /* n is not the layout's keypoint count */
#define FOREWARN_TRACKER_NON_FINITE (-2) /* a confidence, or a coordinate of an observed keypoint, is NaN or infinite */

/* Maps one frame of `layout`'s keypoints (kp[i] = {x, y, z, confidence}, n of them) to the ten
 * joints (NaN where invalid) and the valid mask, as the Rust module does. On
 * FOREWARN_TRACKER_NON_FINITE, *bad_keypoint is the keypoint's index (may be NULL). */
static inline int forewarn_map_keypoints(const forewarn_Layout *layout, const double (*kp)[4], uint32_t n,
                                         double min_confidence, double joints[FOREWARN_NUM_JOINTS][3],
                                         uint32_t *valid, uint32_t *bad_keypoint) {
    unsigned char observed[FOREWARN_MAX_KEYPOINTS] = {0};
    uint32_t i, j, v, mask = 0;
    if (n != layout->n_keypoints || n > FOREWARN_MAX_KEYPOINTS) return FOREWARN_TRACKER_COUNT;
    for (i = 0; i < n; i++) {
        int bad = !isfinite(kp[i][3]);
        if (!bad && !(kp[i][3] >= min_confidence)) continue; /* a NaN threshold observes nothing */
        for (v = 0; v < 3 && !bad; v++) bad = !isfinite(kp[i][v]);
        if (bad) {
            if (bad_keypoint) *bad_keypoint = i;
            return FOREWARN_TRACKER_NON_FINITE;
        }
        observed[i] = 1;
    }
    for (j = 0; j < FOREWARN_NUM_JOINTS; j++) {
        const forewarn_JointSource *s = &layout->sources[j];
        for (v = 0; v < 3; v++) joints[j][v] = NAN;
        if (s->kind == FOREWARN_SOURCE_ONE && observed[s->a]) {
            for (v = 0; v < 3; v++) joints[j][v] = kp[s->a][v];
        } else if (s->kind == FOREWARN_SOURCE_MID && observed[s->a] && observed[s->b]) {
            for (v = 0; v < 3; v++) joints[j][v] = 0.5 * (kp[s->a][v] + kp[s->b][v]);
        } else {
            continue;
        }
        mask |= 1u << j;
    }
    if ((mask & 1u) && (mask & 4u)) { /* hip (0) and neck (2) */
        for (j = 0; j < FOREWARN_NUM_JOINTS; j++) {
            if (layout->sources[j].kind != FOREWARN_SOURCE_SPINE_RULE) continue;
            for (v = 0; v < 3; v++) joints[j][v] = joints[0][v] + FOREWARN_SPINE_FRACTION * (joints[2][v] - joints[0][v]);
            mask |= 1u << j;
        }
    }
    *valid = mask;
    return FOREWARN_TRACKER_OK;
}

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* FOREWARN_WIRE_H */
