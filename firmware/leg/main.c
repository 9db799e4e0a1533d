/* ATmega8 leg controller entry point; the simavr .mmcu section for HIL. */
#include <avr/avr_mcu_section.h>
#include "hal.h"
#include "leg.h"

/* Read by simavr only (stripped from the flash image). */
AVR_MCU(F_CPU, "atmega8");
AVR_MCU_VOLTAGES(5000, 5000, 5000);

static leg_t leg;

int main(void)
{
	hal_init();
	leg_init(&leg);
	for (;;) {
		hal_wdt_kick();
		leg_poll(&leg);
	}
}
