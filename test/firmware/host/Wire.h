// SPDX-FileCopyrightText: 2026 nt_event_control maintainers
// SPDX-License-Identifier: Apache-2.0
//
// The host build has no I2C bus: the type is declared so that SimpleFOC.h compiles.
#ifndef NTEC_HOST_WIRE_H
#define NTEC_HOST_WIRE_H

class TwoWire;
extern TwoWire Wire;

#endif
