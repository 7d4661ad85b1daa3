/*
 * forewarn wire types for C and C++ peers (iceoryx2 C/C++ bindings).
 *
 * These structs match the Rust `#[repr(C)]` payloads of forewarn's crates/sidecar/src/wire.rs byte for byte
 * (sizes and offsets are checked by tests/c_header.rs). Open the iceoryx2 publish-subscribe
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
 */
#ifndef FOREWARN_WIRE_H
#define FOREWARN_WIRE_H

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

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* FOREWARN_WIRE_H */
