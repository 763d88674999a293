#!/bin/sh
# Make a private certificate authority and the certificate of one router (or mTLS client).
#
#   deploy/make-certs.sh DIR NAME HOST...
#
# DIR/ca.pem and DIR/ca.key are made on the first call (keep ca.key off the robots and off
# the routers: it signs new certificates). Each call then makes DIR/NAME.pem and
# DIR/NAME.key: a P-256 key and a certificate for NAME (its common name), valid for each
# HOST (a DNS name or an IP address, checked by the clients that connect), signed by the CA.
# Example: deploy/make-certs.sh certs platform-router platform.example 10.20.0.5
set -eu
if [ $# -lt 3 ]; then
    echo "usage: $0 DIR NAME HOST..." >&2
    exit 2
fi
dir=$1
name=$2
shift 2
days=${EVA_CERT_DAYS:-825}
mkdir -p "$dir"
umask 077
if [ ! -f "$dir/ca.pem" ]; then
    openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days "$days" \
        -subj "/CN=Eva Missions CA" -keyout "$dir/ca.key" -out "$dir/ca.pem" 2>/dev/null
fi
san=""
for host in "$@"; do
    case $host in
        *:*) entry="IP:$host" ;;  # an IPv6 address
        *[!0-9.]*) entry="DNS:$host" ;;  # anything but digits and dots: a DNS name
        *) entry="IP:$host" ;;
    esac
    san="${san:+$san,}$entry"
done
ext="$dir/$name.ext"
printf '%s\n' "subjectAltName=$san" "basicConstraints=critical,CA:FALSE" \
    "keyUsage=critical,digitalSignature" "extendedKeyUsage=serverAuth,clientAuth" > "$ext"
openssl req -new -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -subj "/CN=$name" \
    -keyout "$dir/$name.key" -out "$dir/$name.csr" 2>/dev/null
openssl x509 -req -in "$dir/$name.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca.key" \
    -CAcreateserial -days "$days" -extfile "$ext" -out "$dir/$name.pem" 2>/dev/null
rm -f "$dir/$name.csr" "$ext"
chmod 644 "$dir/ca.pem" "$dir/$name.pem"
echo "$dir/$name.pem $dir/$name.key (CN=$name; $san)"
