# HIL harness (libsimavr, linked statically) and its own test firmware.
CC ?= cc
CFLAGS ?= -O2 -g
CFLAGS += -std=gnu11 -Wall -Wextra -Werror
# simavr's headers include each other without the simavr/ prefix.
CPPFLAGS += -I/usr/include/simavr
LDLIBS := /usr/lib/x86_64-linux-gnu/libsimavr.a -lelf -lpthread -lutil \
	-ldl -lm
AVR_CC ?= avr-gcc
AVR_CFLAGS := -Os -std=gnu11 -Wall -Wextra -Werror -I/usr/include/simavr/avr

B := build
SRC := harness.c board.c wiring.c ptyuart.c
HDR := hil.h ptyuart.h

.PHONY: all testfw clean
all: $(B)/hil-harness testfw

$(B)/hil-harness: $(SRC) $(HDR) Makefile | $(B)
	$(CC) $(CPPFLAGS) $(CFLAGS) -o $@ $(SRC) $(LDLIBS)

testfw: $(B)/testfw-master.elf $(B)/testfw-leg.elf

$(B)/testfw-master.elf: testfw/master.c testfw/testfw.h Makefile | $(B)
	$(AVR_CC) -mmcu=atmega128 -DF_CPU=16000000UL $(AVR_CFLAGS) -o $@ $<

$(B)/testfw-leg.elf: testfw/leg.c testfw/testfw.h Makefile | $(B)
	$(AVR_CC) -mmcu=atmega8 -DF_CPU=8000000UL $(AVR_CFLAGS) -o $@ $<

$(B):
	mkdir -p $@

clean:
	rm -rf $(B)
