/* teleop_contract.h — the driver contract v3 of the assistive teleoperation loop (docs/DRIVER.md). */
/* Generated from the Rust layout by shm_types::layout — do not edit; regenerate with: UPDATE_BINDINGS=1 cargo test --release -p shm-types --test bindings */
#ifndef TELEOP_CONTRACT_H
#define TELEOP_CONTRACT_H

#include <stdint.h>

/* contract: version, array sizes, channel settings and the watchdog */
#define TELEOP_CONTRACT_VERSION 3u
#define TELEOP_JOINTS 6u
#define TELEOP_MAX_TASK_STATES 16u
#define TELEOP_MAX_GESTEMES 32u
#define TELEOP_MAX_PUBLISHERS 1u
#define TELEOP_MAX_SUBSCRIBERS 4u
#define TELEOP_SUBSCRIBER_BUFFER 16u
#define TELEOP_HISTORY_SIZE 0u
#define TELEOP_MAX_NOTIFIERS 4u
#define TELEOP_MAX_LISTENERS 4u
#define TELEOP_WATCHDOG_TICKS 2u
#define TELEOP_INTENT_SEQUENCE_NONE UINT64_MAX

/* joint_status: bits of PlantStateMsg.joint_status (per module) */
#define TELEOP_JOINT_STATUS_HALTED 1u
#define TELEOP_JOINT_STATUS_MOTION 2u
#define TELEOP_JOINT_STATUS_BEYOND_LIMIT 4u
#define TELEOP_JOINT_STATUS_ERROR 8u

/* state_flags: bits of PlantStateMsg.flags */
#define TELEOP_STATE_FLAGS_END_OF_RUN 1u
#define TELEOP_STATE_FLAGS_EMERGENCY_STOP 2u
#define TELEOP_STATE_FLAGS_WATCHDOG_HALT 4u

/* truth_phase: values of GroundTruthMsg.phase */
#define TELEOP_TRUTH_PHASE_FOLLOWING 0u
#define TELEOP_TRUTH_PHASE_DEVIATING 1u
#define TELEOP_TRUTH_PHASE_RETURNING 2u
#define TELEOP_TRUTH_PHASE_DONE 3u

/* command_mode: values of CommandMsg.mode */
#define TELEOP_COMMAND_MODE_VELOCITY 0u
#define TELEOP_COMMAND_MODE_HALT 1u

/* Service names: teleop/<run>/<channel> and its event service teleop/<run>/<channel>/wake. */
#define TELEOP_CHANNEL_STATE "state"
#define TELEOP_TYPE_NAME_STATE "teleop::PlantState::v3"
#define TELEOP_CHANNEL_COMMAND "command"
#define TELEOP_TYPE_NAME_COMMAND "teleop::Command::v3"
#define TELEOP_CHANNEL_INTENT "intent"
#define TELEOP_TYPE_NAME_INTENT "teleop::Intent::v3"
#define TELEOP_CHANNEL_TRUTH "truth"
#define TELEOP_TYPE_NAME_TRUTH "teleop::GroundTruth::v3"

/* PlantStateMsg on teleop/<run>/state: 408 bytes, aligned to 8; iceoryx2 type name "teleop::PlantState::v3". */
typedef struct PlantStateMsg {
    uint64_t sequence; /* offset 0 */
    uint64_t publish_ns; /* offset 8 */
    double time; /* offset 16 */
    double period; /* offset 24 */
    double joint_positions[6]; /* offset 32 */
    double joint_velocities[6]; /* offset 80 */
    double applied_commands[6]; /* offset 128 */
    double wrench_sensor[6]; /* offset 176 */
    double wrench_tool_base[6]; /* offset 224 */
    double tool_position[3]; /* offset 272 */
    double tool_orientation[4]; /* offset 296 */
    double sensor_age; /* offset 328 */
    uint32_t joint_status[6]; /* offset 336 */
    uint32_t sensor_status; /* offset 360 */
    uint32_t flags; /* offset 364 */
    int16_t raw_counts[6]; /* offset 368 */
    uint8_t filter_id; /* offset 380 */
    uint8_t _pad[3]; /* offset 381 */
    uint64_t rejected_commands; /* offset 384 */
    uint64_t session; /* offset 392 */
    uint64_t arm_id; /* offset 400 */
} PlantStateMsg;

/* CommandMsg on teleop/<run>/command: 120 bytes, aligned to 8; iceoryx2 type name "teleop::Command::v3". */
typedef struct CommandMsg {
    uint64_t sequence; /* offset 0 */
    double time; /* offset 8 */
    uint64_t receive_ns; /* offset 16 */
    uint64_t send_ns; /* offset 24 */
    double joint_velocities[6]; /* offset 32 */
    uint32_t mode; /* offset 80 */
    uint32_t reasons; /* offset 84 */
    uint64_t intent_sequence; /* offset 88 */
    double fixture_weight; /* offset 96 */
    uint64_t refused_intents; /* offset 104 */
    uint64_t budget_overruns; /* offset 112 */
} CommandMsg;

/* IntentMsg on teleop/<run>/intent: 528 bytes, aligned to 8; iceoryx2 type name "teleop::Intent::v3". */
typedef struct IntentMsg {
    uint64_t sequence; /* offset 0 */
    double time; /* offset 8 */
    uint64_t send_ns; /* offset 16 */
    uint64_t compute_ns; /* offset 24 */
    double state_probs[16]; /* offset 32 */
    double gesteme_probs[32]; /* offset 160 */
    double confidence; /* offset 416 */
    uint64_t symbols; /* offset 424 */
    uint64_t superseded_states; /* offset 432 */
    uint32_t state_count; /* offset 440 */
    uint32_t gesteme_count; /* offset 444 */
    uint32_t most_probable; /* offset 448 */
    uint32_t gesteme; /* offset 452 */
    uint32_t cusum_alarm; /* offset 456 */
    uint32_t deadline_met; /* offset 460 */
    double log_likelihood; /* offset 464 */
    double cusum_statistic; /* offset 472 */
    uint64_t evidence_sequence; /* offset 480 */
    double evidence_age; /* offset 488 */
    uint64_t budget_overruns; /* offset 496 */
    uint64_t lost_states; /* offset 504 */
    uint64_t deferred_symbols; /* offset 512 */
    uint64_t previous_work_ns; /* offset 520 */
} IntentMsg;

/* GroundTruthMsg on teleop/<run>/truth: 192 bytes, aligned to 8; iceoryx2 type name "teleop::GroundTruth::v3". OPTIONAL: published by plant-sim only; a real driver need not publish it and nothing in the loop reads it (tools score the loop with it). */
typedef struct GroundTruthMsg {
    uint64_t sequence; /* offset 0 */
    uint64_t session; /* offset 8 */
    double time; /* offset 16 */
    double hand_force[3]; /* offset 24 */
    double intent_point[3]; /* offset 48 */
    double true_wrench[6]; /* offset 72 */
    double contact_force[3]; /* offset 120 */
    double clearance; /* offset 144 */
    uint64_t contact_ticks; /* offset 152 */
    uint64_t contact_events; /* offset 160 */
    int32_t sub_task; /* offset 168 */
    int32_t gesteme; /* offset 172 */
    int32_t script_entry; /* offset 176 */
    uint32_t phase; /* offset 180 */
    uint32_t contacts; /* offset 184 */
    uint8_t _pad[4]; /* offset 188 */
} GroundTruthMsg;

#if defined(__cplusplus)
#define TELEOP_STATIC_ASSERT static_assert
#else
#define TELEOP_STATIC_ASSERT _Static_assert
#endif
#include <stddef.h>
TELEOP_STATIC_ASSERT(sizeof(PlantStateMsg) == 408, "PlantStateMsg size");
TELEOP_STATIC_ASSERT(_Alignof(PlantStateMsg) == 8, "PlantStateMsg alignment");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, sequence) == 0, "PlantStateMsg.sequence offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, publish_ns) == 8, "PlantStateMsg.publish_ns offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, time) == 16, "PlantStateMsg.time offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, period) == 24, "PlantStateMsg.period offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, joint_positions) == 32, "PlantStateMsg.joint_positions offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, joint_velocities) == 80, "PlantStateMsg.joint_velocities offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, applied_commands) == 128, "PlantStateMsg.applied_commands offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, wrench_sensor) == 176, "PlantStateMsg.wrench_sensor offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, wrench_tool_base) == 224, "PlantStateMsg.wrench_tool_base offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, tool_position) == 272, "PlantStateMsg.tool_position offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, tool_orientation) == 296, "PlantStateMsg.tool_orientation offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, sensor_age) == 328, "PlantStateMsg.sensor_age offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, joint_status) == 336, "PlantStateMsg.joint_status offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, sensor_status) == 360, "PlantStateMsg.sensor_status offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, flags) == 364, "PlantStateMsg.flags offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, raw_counts) == 368, "PlantStateMsg.raw_counts offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, filter_id) == 380, "PlantStateMsg.filter_id offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, _pad) == 381, "PlantStateMsg._pad offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, rejected_commands) == 384, "PlantStateMsg.rejected_commands offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, session) == 392, "PlantStateMsg.session offset");
TELEOP_STATIC_ASSERT(offsetof(PlantStateMsg, arm_id) == 400, "PlantStateMsg.arm_id offset");
TELEOP_STATIC_ASSERT(sizeof(CommandMsg) == 120, "CommandMsg size");
TELEOP_STATIC_ASSERT(_Alignof(CommandMsg) == 8, "CommandMsg alignment");
TELEOP_STATIC_ASSERT(offsetof(CommandMsg, sequence) == 0, "CommandMsg.sequence offset");
TELEOP_STATIC_ASSERT(offsetof(CommandMsg, time) == 8, "CommandMsg.time offset");
TELEOP_STATIC_ASSERT(offsetof(CommandMsg, receive_ns) == 16, "CommandMsg.receive_ns offset");
TELEOP_STATIC_ASSERT(offsetof(CommandMsg, send_ns) == 24, "CommandMsg.send_ns offset");
TELEOP_STATIC_ASSERT(offsetof(CommandMsg, joint_velocities) == 32, "CommandMsg.joint_velocities offset");
TELEOP_STATIC_ASSERT(offsetof(CommandMsg, mode) == 80, "CommandMsg.mode offset");
TELEOP_STATIC_ASSERT(offsetof(CommandMsg, reasons) == 84, "CommandMsg.reasons offset");
TELEOP_STATIC_ASSERT(offsetof(CommandMsg, intent_sequence) == 88, "CommandMsg.intent_sequence offset");
TELEOP_STATIC_ASSERT(offsetof(CommandMsg, fixture_weight) == 96, "CommandMsg.fixture_weight offset");
TELEOP_STATIC_ASSERT(offsetof(CommandMsg, refused_intents) == 104, "CommandMsg.refused_intents offset");
TELEOP_STATIC_ASSERT(offsetof(CommandMsg, budget_overruns) == 112, "CommandMsg.budget_overruns offset");
TELEOP_STATIC_ASSERT(sizeof(IntentMsg) == 528, "IntentMsg size");
TELEOP_STATIC_ASSERT(_Alignof(IntentMsg) == 8, "IntentMsg alignment");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, sequence) == 0, "IntentMsg.sequence offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, time) == 8, "IntentMsg.time offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, send_ns) == 16, "IntentMsg.send_ns offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, compute_ns) == 24, "IntentMsg.compute_ns offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, state_probs) == 32, "IntentMsg.state_probs offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, gesteme_probs) == 160, "IntentMsg.gesteme_probs offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, confidence) == 416, "IntentMsg.confidence offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, symbols) == 424, "IntentMsg.symbols offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, superseded_states) == 432, "IntentMsg.superseded_states offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, state_count) == 440, "IntentMsg.state_count offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, gesteme_count) == 444, "IntentMsg.gesteme_count offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, most_probable) == 448, "IntentMsg.most_probable offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, gesteme) == 452, "IntentMsg.gesteme offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, cusum_alarm) == 456, "IntentMsg.cusum_alarm offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, deadline_met) == 460, "IntentMsg.deadline_met offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, log_likelihood) == 464, "IntentMsg.log_likelihood offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, cusum_statistic) == 472, "IntentMsg.cusum_statistic offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, evidence_sequence) == 480, "IntentMsg.evidence_sequence offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, evidence_age) == 488, "IntentMsg.evidence_age offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, budget_overruns) == 496, "IntentMsg.budget_overruns offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, lost_states) == 504, "IntentMsg.lost_states offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, deferred_symbols) == 512, "IntentMsg.deferred_symbols offset");
TELEOP_STATIC_ASSERT(offsetof(IntentMsg, previous_work_ns) == 520, "IntentMsg.previous_work_ns offset");
TELEOP_STATIC_ASSERT(sizeof(GroundTruthMsg) == 192, "GroundTruthMsg size");
TELEOP_STATIC_ASSERT(_Alignof(GroundTruthMsg) == 8, "GroundTruthMsg alignment");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, sequence) == 0, "GroundTruthMsg.sequence offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, session) == 8, "GroundTruthMsg.session offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, time) == 16, "GroundTruthMsg.time offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, hand_force) == 24, "GroundTruthMsg.hand_force offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, intent_point) == 48, "GroundTruthMsg.intent_point offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, true_wrench) == 72, "GroundTruthMsg.true_wrench offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, contact_force) == 120, "GroundTruthMsg.contact_force offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, clearance) == 144, "GroundTruthMsg.clearance offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, contact_ticks) == 152, "GroundTruthMsg.contact_ticks offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, contact_events) == 160, "GroundTruthMsg.contact_events offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, sub_task) == 168, "GroundTruthMsg.sub_task offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, gesteme) == 172, "GroundTruthMsg.gesteme offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, script_entry) == 176, "GroundTruthMsg.script_entry offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, phase) == 180, "GroundTruthMsg.phase offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, contacts) == 184, "GroundTruthMsg.contacts offset");
TELEOP_STATIC_ASSERT(offsetof(GroundTruthMsg, _pad) == 188, "GroundTruthMsg._pad offset");

#endif /* TELEOP_CONTRACT_H */
