# HIL harness (libsimavr, linked statically) and its own test firmware.
CC ?= cc
CFLAGS ?= -O2 -g
CFLAGS += -std=gnu11 -Wall -Wextra -Werror
PKG_CONFIG ?= pkg-config

# simavr's headers are included by their own names (<sim_avr.h>), as they
# include each other; the directory and the library come from simavr.pc when
# pkg-config knows it, else from the compiler's default paths (Debian: the
# multiarch directory, whatever the architecture). -isystem: their warnings
# are not ours to fix under -Werror.
SIMAVR_INC := $(or $(patsubst -I%,%,$(filter -I%,$(shell \
	$(PKG_CONFIG) --cflags-only-I simavr 2>/dev/null))),/usr/include/simavr)
SIMAVR_LIBDIRS := $(shell $(PKG_CONFIG) --libs-only-L simavr 2>/dev/null)
PROTOCOL_INC := ../firmware/common
CPPFLAGS += -isystem $(SIMAVR_INC) -I$(PROTOCOL_INC)
# Static libsimavr: the binary needs no simavr library where it runs.
LDLIBS := $(SIMAVR_LIBDIRS) -Wl,-Bstatic -lsimavr -Wl,-Bdynamic -lelf \
	-lpthread -lutil -ldl -lm
AVR_CC ?= avr-gcc
AVR_CFLAGS := -Os -std=gnu11 -Wall -Wextra -Werror -I$(SIMAVR_INC)/avr

B := build
SRC := harness.c board.c wiring.c ptyuart.c
HDR := hil.h ptyuart.h $(PROTOCOL_INC)/ragno_protocol.h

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
