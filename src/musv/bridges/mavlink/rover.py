"""What ArduPilot Rover says about itself on MAVLink: mode numbers and the constants used here.

Plain numbers, so that the CLI and a bridge can use them without pymavlink.
Values are those of the MAVLink common dialect and of ArduPilot's
``Rover/mode.h`` (``Mode::Number``).
"""

from __future__ import annotations

from enum import IntEnum


class RoverMode(IntEnum):
    """ArduPilot Rover's custom mode numbers (``HEARTBEAT.custom_mode``)."""

    MANUAL = 0
    ACRO = 1
    STEERING = 3
    HOLD = 4
    LOITER = 5
    FOLLOW = 6
    SIMPLE = 7
    DOCK = 8
    CIRCLE = 9
    AUTO = 10
    RTL = 11
    SMART_RTL = 12
    GUIDED = 15
    INITIALISING = 16


#: Modes the simulator implements. Without an RC transmitter MANUAL and HOLD
#: both leave the propeller stopped; GUIDED follows the targets it receives.
SUPPORTED_MODES = frozenset({RoverMode.MANUAL, RoverMode.HOLD, RoverMode.GUIDED})

# HEARTBEAT (common.xml)
MAV_TYPE_SURFACE_BOAT = 11
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1

# COMMAND_LONG / COMMAND_ACK
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
#: ArduPilot answers the SET_MODE message with a COMMAND_ACK whose command is
#: the message id of SET_MODE (11).
MSG_ID_SET_MODE = 11

# SET_POSITION_TARGET_LOCAL_NED
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_LOCAL_OFFSET_NED = 7
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_OFFSET_NED = 9
POSITION_TARGET_TYPEMASK_POS_IGNORE = 0b000000000111
POSITION_TARGET_TYPEMASK_VEL_IGNORE = 0b000000111000
POSITION_TARGET_TYPEMASK_ACC_IGNORE = 0b000111000000
POSITION_TARGET_TYPEMASK_YAW_IGNORE = 0b010000000000
POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE = 0b100000000000
#: The bits Rover tests for "ignored" (``Rover/defines.h``, ``MAVLINK_SET_POS_TYPE_MASK_*``):
#: x and y only, and a vector counts as ignored when *any* of its bits is set.
ROVER_POS_IGNORE_BITS = 0b000000000011
ROVER_VEL_IGNORE_BITS = 0b000000011000
ROVER_ACC_IGNORE_BITS = 0b000011000000
#: The type mask of a velocity + yaw target (position, acceleration and yaw rate ignored).
#: Rover sails it astern whenever vx < 0 (``docs/live.md``); the bridge sends it only with
#: a zero velocity (a stop), never to move.
TYPE_MASK_VELOCITY_YAW = (POSITION_TARGET_TYPEMASK_POS_IGNORE | POSITION_TARGET_TYPEMASK_ACC_IGNORE
                          | POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
#: The type mask of a velocity-only target (heading along the velocity): always ahead.
TYPE_MASK_VELOCITY = TYPE_MASK_VELOCITY_YAW | POSITION_TARGET_TYPEMASK_YAW_IGNORE
#: ``is_negative`` of ArduPilot's ``AP_Math``: a value counts as negative at or below -FLT_EPSILON.
FLT_EPSILON = 1.1920929e-07

# SET_ATTITUDE_TARGET
ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE = 4
ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE = 64
ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE = 128
#: The type mask of a heading + thrust target (body rates ignored, attitude and thrust used).
TYPE_MASK_ATTITUDE_THRUST = 0b111

# Telemetry message ids, for MAV_CMD_SET_MESSAGE_INTERVAL
MSG_ID_HEARTBEAT = 0
MSG_ID_LOCAL_POSITION_NED = 32
MSG_ID_GLOBAL_POSITION_INT = 33
MSG_ID_ATTITUDE = 30
MSG_ID_VFR_HUD = 74
