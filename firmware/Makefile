# The v2 firmware for the Arduino Mega, built with Debian's gcc-avr, avr-libc, binutils-avr
# and arduino-core-avr, plus the simavr harness that runs it in the loop.
#
#   make                      build/atmega1280/quadgs_v2.{elf,hex} and the size report
#   make MCU=atmega2560       the same for a Mega 2560 (build/atmega2560/)
#   make BAUD=57600           another UART0 baud rate (default: PROTOCOL.md's 115200)
#   make EXTRA_DEFINES=-DESC_TICK_LEAD_US=4000u BUILD=/tmp/x   experiments
#   make harness              build/host/libquadgs_fil.so (simavr, loaded by simulator/avr.py)
#   make ide                  build/ide/quadgs_v2/: one folder the Arduino IDE opens
#   make flash PORT=/dev/ttyACM0   avrdude through the Mega's bootloader
#   make clean

MCU ?= atmega1280
F_CPU ?= 16000000L
BAUD ?= 115200
# UART0 rings [bytes]: the Arduino core's default is 64 each (what an IDE build gets).
TX_BUFFER ?= 256
RX_BUFFER ?= 128
ARDUINO_DIR ?= /usr/share/arduino/hardware/arduino/avr
PORT ?= /dev/ttyACM0
# The estimator/controller core, shared with the host build of the twin tests.
QG_CORE_DIR ?= core

BUILD ?= build/$(MCU)
HOST_BUILD := build/host
SKETCH := quadgs_v2
CORE_DIR := $(ARDUINO_DIR)/cores/arduino
WIRE_DIR := $(ARDUINO_DIR)/libraries/Wire/src

# Flash left to the sketch with the bootloader in place, and the SRAM (boards.txt).
ifeq ($(MCU),atmega2560)
  BOARD_DEFINE := ARDUINO_AVR_MEGA2560
  FLASH_LIMIT := 253952
  AVRDUDE_PROGRAMMER := wiring
  AVRDUDE_BAUD := 115200
else ifeq ($(MCU),atmega1280)
  BOARD_DEFINE := ARDUINO_AVR_MEGA
  FLASH_LIMIT := 126976
  AVRDUDE_PROGRAMMER := arduino
  AVRDUDE_BAUD := 57600
else
  $(error MCU must be atmega1280 or atmega2560, not $(MCU))
endif
RAM_LIMIT := 8192

CC := avr-gcc
CXX := avr-g++
OBJCOPY := avr-objcopy
SIZE := avr-size

# Debian's core with gcc-avr 5.4 needs DECIMAL_DIG spelled out. The serial buffers are
# enlarged so that a full telemetry line (about 145 bytes) never blocks the tick.
DEFINES := -DF_CPU=$(F_CPU) -DARDUINO=10807 -D$(BOARD_DEFINE) -DARDUINO_ARCH_AVR \
  -DDECIMAL_DIG=__DECIMAL_DIG__ -DSERIAL_TX_BUFFER_SIZE=$(TX_BUFFER) \
  -DSERIAL_RX_BUFFER_SIZE=$(RX_BUFFER) \
  -DQUADGS_BAUD=$(BAUD)UL $(EXTRA_DEFINES)
INCLUDES := -I$(CORE_DIR) -I$(ARDUINO_DIR)/variants/mega -I$(WIRE_DIR) -I$(WIRE_DIR)/utility \
  -I$(QG_CORE_DIR) -I$(SKETCH)
COMMON := -mmcu=$(MCU) -Os -g -ffunction-sections -fdata-sections $(DEFINES) $(INCLUDES)
# Warnings for our code only: Debian's Arduino core and Wire have their own (fallthrough).
WARN := -Wall -Wextra
CFLAGS := $(COMMON) -std=gnu11
# The estimator core is checked against its host build: no contraction of a*b+c.
CORE_CFLAGS := $(CFLAGS) -ffp-contract=off $(WARN)
CXXFLAGS := $(COMMON) -std=gnu++11 -fno-exceptions -fno-threadsafe-statics -fpermissive
LDFLAGS := -mmcu=$(MCU) -Os -Wl,--gc-sections
LDLIBS := -lm

ARDUINO_C := wiring.c wiring_digital.c wiring_analog.c hooks.c
ARDUINO_CXX := main.cpp HardwareSerial.cpp HardwareSerial0.cpp Print.cpp Stream.cpp \
  WString.cpp abi.cpp new.cpp
CORE_C := $(wildcard $(QG_CORE_DIR)/*.c)
SKETCH_CXX := $(wildcard $(SKETCH)/*.cpp)

OBJS := $(addprefix $(BUILD)/arduino/,$(ARDUINO_C:.c=.o) $(ARDUINO_CXX:.cpp=.o)) \
  $(BUILD)/arduino/Wire.o $(BUILD)/arduino/twi.o \
  $(patsubst $(QG_CORE_DIR)/%.c,$(BUILD)/core/%.o,$(CORE_C)) \
  $(patsubst $(SKETCH)/%.cpp,$(BUILD)/sketch/%.o,$(SKETCH_CXX)) \
  $(BUILD)/sketch/$(SKETCH).o

.PHONY: all size harness ide flash clean
all: $(BUILD)/$(SKETCH).hex size

$(BUILD)/arduino/%.o: $(CORE_DIR)/%.c | $(BUILD)/arduino
	$(CC) $(CFLAGS) -c $< -o $@
$(BUILD)/arduino/%.o: $(CORE_DIR)/%.cpp | $(BUILD)/arduino
	$(CXX) $(CXXFLAGS) -c $< -o $@
$(BUILD)/arduino/Wire.o: $(WIRE_DIR)/Wire.cpp | $(BUILD)/arduino
	$(CXX) $(CXXFLAGS) -c $< -o $@
# gcc-avr 5.4 does not know the fallthrough attribute Debian's twi.c uses.
$(BUILD)/arduino/twi.o: $(WIRE_DIR)/utility/twi.c | $(BUILD)/arduino
	$(CC) $(CFLAGS) -w -c $< -o $@
$(BUILD)/core/%.o: $(QG_CORE_DIR)/%.c $(wildcard $(QG_CORE_DIR)/*.h) | $(BUILD)/core
	$(CC) $(CORE_CFLAGS) -c $< -o $@
$(BUILD)/sketch/%.o: $(SKETCH)/%.cpp $(wildcard $(SKETCH)/*.h core/*.h) | $(BUILD)/sketch
	$(CXX) $(CXXFLAGS) $(WARN) -c $< -o $@
# The .ino is plain C++ here: it declares its own functions, so no prototypes are generated.
$(BUILD)/sketch/$(SKETCH).o: $(SKETCH)/$(SKETCH).ino $(wildcard $(SKETCH)/*.h core/*.h) | $(BUILD)/sketch
	$(CXX) $(CXXFLAGS) $(WARN) -x c++ -c $< -o $@

$(BUILD)/$(SKETCH).elf: $(OBJS)
	$(CC) $(LDFLAGS) $^ $(LDLIBS) -o $@
$(BUILD)/$(SKETCH).hex: $(BUILD)/$(SKETCH).elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

# Flash = .text + .data (the initialised data is stored in flash too); RAM = .data + .bss,
# before the stack and the heap.
size: $(BUILD)/$(SKETCH).elf
	@$(SIZE) -A $< | awk -v mcu=$(MCU) -v flim=$(FLASH_LIMIT) -v rlim=$(RAM_LIMIT) \
	  '$$1==".text"{t=$$2} $$1==".data"{d=$$2} $$1==".bss"{b=$$2} END{ \
	  printf "%s flash: %d of %d bytes (%.1f%%)\n", mcu, t+d, flim, 100*(t+d)/flim; \
	  printf "%s ram:   %d of %d bytes (%.1f%%) static (.data + .bss)\n", mcu, d+b, rlim, 100*(d+b)/rlim }'

$(BUILD)/arduino $(BUILD)/core $(BUILD)/sketch $(HOST_BUILD):
	mkdir -p $@

# The firmware-in-the-loop harness: libsimavr 1.6 from Debian (libsimavr-dev ships the
# headers; the shared library is libsimavr.so.2).
HOST_CC ?= cc
SIMAVR_CFLAGS := $(shell pkg-config --cflags simavr 2>/dev/null || echo -I/usr/include/simavr)
harness: $(HOST_BUILD)/libquadgs_fil.so
$(HOST_BUILD)/libquadgs_fil.so: harness/fil.c harness/fil.h | $(HOST_BUILD)
	$(HOST_CC) -O2 -g -Wall -Wextra -std=gnu11 -fPIC -shared $(SIMAVR_CFLAGS) -Iharness \
	  harness/fil.c -o $@ -l:libsimavr.so.2

# The Arduino IDE compiles one folder: the sketch with the core copied beside it.
ide: | build
	rm -rf build/ide/$(SKETCH)
	mkdir -p build/ide/$(SKETCH)
	cp $(SKETCH)/* core/*.c core/*.h build/ide/$(SKETCH)/
	@echo "open build/ide/$(SKETCH)/$(SKETCH).ino in the Arduino IDE"
build:
	mkdir -p build

flash: $(BUILD)/$(SKETCH).hex
	avrdude -p $(MCU) -c $(AVRDUDE_PROGRAMMER) -P $(PORT) -b $(AVRDUDE_BAUD) -D \
	  -U flash:w:$<:i

clean:
	rm -rf build
