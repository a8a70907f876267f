// SPDX-FileCopyrightText: 2026 nt_event_control maintainers
// SPDX-License-Identifier: Apache-2.0
//
// The host build's Arduino core: ArduinoCore-API's declarations (Print, Stream, String, the
// pin and time functions of api/Common.h) with this host's definitions (host_arduino.cpp), the
// pin names the sketch uses, and Serial (a pseudo-terminal, host_serial.cpp).
#ifndef NTEC_HOST_ARDUINO_H
#define NTEC_HOST_ARDUINO_H

#include "api/ArduinoAPI.h"
#include "api/HardwareSerial.h"

using namespace arduino;

// STM32-style pin names of the sketch, and analog pins; any distinct numbers do on the host
enum HostPin : pin_size_t {
  PA4 = 4, PA8 = 8, PA9 = 9, PA10 = 10, PB10 = 26,
  A0 = 40, A1 = 41, A2 = 42, A3 = 43,
  HOST_PIN_COUNT = 64,
};
#define digitalPinToInterrupt(p) (p)

class HostSerial : public arduino::HardwareSerial {
 public:
  void begin(unsigned long baud) override;
  void begin(unsigned long baud, uint16_t config) override;
  void end() override {}
  int available(void) override;
  int peek(void) override;
  int read(void) override;
  void flush(void) override {}
  size_t write(uint8_t c) override;
  size_t write(const uint8_t* buffer, size_t size) override;
  using Print::write;
  operator bool() override { return true; }
};
extern HostSerial Serial;

#endif
