// SPDX-FileCopyrightText: 2026 nt_event_control maintainers
// SPDX-License-Identifier: Apache-2.0
//
// The host build's SPI bus: ArduinoCore-API's HardwareSPI with the magnetic sensor on it.  A
// 16-bit transfer answers the previous command with the rotor's angle as a 14-bit count (an
// AS5047's frame: the angle register's data in bits 0-13), from the motor model.
#ifndef NTEC_HOST_SPI_H
#define NTEC_HOST_SPI_H

#include "Arduino.h"
#include "api/HardwareSPI.h"

class HostSPI : public arduino::HardwareSPI {
 public:
  uint8_t transfer(uint8_t data) override { return (uint8_t)transfer16(data); }
  uint16_t transfer16(uint16_t data) override;
  void transfer(void* buf, size_t count) override;
  void usingInterrupt(int) override {}
  void notUsingInterrupt(int) override {}
  void beginTransaction(arduino::SPISettings) override {}
  void endTransaction(void) override {}
  void attachInterrupt() override {}
  void detachInterrupt() override {}
  void begin() override {}
  void end() override {}
};
extern HostSPI SPI;  // SPIClass is ArduinoCore-API's HardwareSPI

#endif
