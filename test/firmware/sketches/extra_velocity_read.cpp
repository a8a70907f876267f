// SPDX-FileCopyrightText: 2026 nt_event_control maintainers
// SPDX-License-Identifier: Apache-2.0
//
// Test-only: the package's sketch, whose loop() also reads the velocity itself right after
// move() (to print or use it): a second LPF_velocity call within the same microsecond, which
// with Tf = 0 makes alpha = 0 / 0 = NaN for good (lowpass_filter.cpp).  The package's loop()
// is kept as it is and called from this one.
#define loop package_loop
#include "../../../firmware/nt_event_control_board/nt_event_control_board.ino"
#undef loop

extern "C" void loop() {
  package_loop();
  motor.shaftVelocity();
}
