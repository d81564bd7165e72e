# ATmega8 heliport firmware.  `make` builds heliport.elf and heliport.hex, `make size`
# reports flash and RAM (the ATmega8 has 8 KB / 1 KB), `make flash` programs a real board.
MCU      = atmega8
F_CPU    = 8000000UL
CC       = avr-gcc
OBJCOPY  = avr-objcopy
SIZE     = avr-size
CFLAGS   = -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu99 -Wall -Wextra -Werror
# avrdude: an ISP programmer on the board's JP7 header (e.g. USBasp); fuses for the internal
# 8 MHz RC oscillator and brown-out detection at 4.0 V: low 0x24, high 0xD9 (`make fuses`).
PROGRAMMER ?= usbasp
PORT       ?= usb

.PHONY: all size flash fuses clean
all: heliport.elf heliport.hex

heliport.elf: heliport.c
	$(CC) $(CFLAGS) -o $@ $<

heliport.hex: heliport.elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

size: heliport.elf
	$(SIZE) --format=avr --mcu=$(MCU) $< 2>/dev/null || $(SIZE) $<

flash: heliport.hex
	avrdude -c $(PROGRAMMER) -P $(PORT) -p m8 -U flash:w:heliport.hex:i

fuses:
	avrdude -c $(PROGRAMMER) -P $(PORT) -p m8 -U lfuse:w:0x24:m -U hfuse:w:0xd9:m

clean:
	rm -f heliport.elf heliport.hex
